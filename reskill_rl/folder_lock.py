"""One writer per folder: the lock that ``reskill train``, ``train-skills`` and ``collect`` hold on
the folder they write, so that a second process on a live folder is refused instead of interleaving
its rows with the first one's.

The lock is ``fcntl.flock`` on ``FOLDER/.reskill.lock``, a file that also records its holder (pid,
host, command, since when). ``flock`` because the kernel drops it when its holder dies, however
(``kill -9``, out of memory, a reboot): liveness is the kernel's, so a reused pid cannot make a dead
holder look alive, and no heartbeat is needed. The file stays behind only when its holder was
killed; the next writer finds its record, sees the lock free and takes it over, saying so.

A kernel knows only its own holders, so a record left on a shared filesystem by another machine
(another boot id) is not taken over: the writer there may still run if the filesystem's locks do
not reach across machines. The refusal names that host and the way on: remove the lock file once
that run is known to be over. On a filesystem without ``flock`` (``ENOLCK``, ``EOPNOTSUPP``) the
record alone decides (same boot, pid alive with the recorded start time), which cannot exclude two
writers starting in the same instant.

Readers (``evaluate``, ``compare``, the plots) take no lock. The lock excludes other processes:
within one, locks taken again on a folder share the one (say, a retry of a run whose failed start
is still referenced by a traceback). :class:`FolderInUse` is a ``FileExistsError``, so the
``reskill`` command ends with one line and exit status 2.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import fcntl
import json
import os
import shlex
import socket
import sys
import weakref
from pathlib import Path
from typing import Any

LOCK_NAME = ".reskill.lock"
"""The lock file inside a locked folder; git-ignored, and removed when its holder ends."""

_NO_FLOCK = {errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL}
_HELD: dict[str, _Held] = {}  # folder (real path) -> this process's lock on it


class FolderInUse(FileExistsError):
    """Another process holds the folder's lock (or may: a holder on another host)."""


def boot_id() -> str:
    """This kernel's boot id (``/proc/sys/kernel/random/boot_id``; empty where there is none)."""
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return ""


def process_start(pid: int) -> str | None:
    """When process ``pid`` started, in clock ticks since boot (``/proc/PID/stat``, field 22), or
    ``None`` if there is no such process: a pid reused by a later process has another start."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]


def command_line() -> str:
    """This process's command, as a user would type it (``reskill train --resume runs/x``)."""
    if sys.argv[0] == "-c" or Path(sys.argv[0]).name == "__main__.py":  # python -c / python -m
        argv = ["python", *sys.orig_argv[1:]]
    else:
        argv = [Path(sys.argv[0]).name, *sys.argv[1:]]
    command = shlex.join(argv)
    return command if len(command) <= 300 else command[:297] + "..."


def describe(holder: dict[str, Any]) -> str:
    """``pid 123 on host h (`reskill train ...`, since 2025-01-01T12:00:00+00:00)``."""
    return (
        f"pid {holder.get('pid', '?')} on host {holder.get('host', '?')} "
        f"(`{holder.get('command', '?')}`, since {holder.get('since', '?')})"
    )


def _read_record(fd: int) -> dict[str, Any] | None:
    """The holder record in the lock file (``None`` if empty; ``{}`` if unreadable: cut mid-write)."""
    raw = os.pread(fd, 65536, 0)
    if not raw.strip():
        return None
    try:
        record = json.loads(raw)
    except ValueError:
        return {}
    return record if isinstance(record, dict) else {}


def _alive_here(record: dict[str, Any]) -> bool:
    """Whether the record's holder runs on this kernel now (same boot, same pid and start)."""
    if record.get("boot_id") != boot_id() or not isinstance(record.get("pid"), int):
        return False
    return process_start(record["pid"]) == record.get("start")


class _Held:
    """This process's lock on one folder: its open, flocked lock file, shared by nested takers."""

    def __init__(self, folder: Path, key: str, what: str):
        self.folder, self.key, self.what = folder, key, what  # folder as given, for messages
        self.path = Path(key) / LOCK_NAME
        self.pid, self.count = os.getpid(), 0
        self.created = self._make_folder()
        try:
            self.fd = self._lock()
        except BaseException:
            self._remove_created()
            raise

    def _make_folder(self) -> Path | None:
        """Make ``folder`` (and missing parents); returns the topmost folder made, or ``None``."""
        top = None
        folder = Path(self.key)
        for parent in (folder, *folder.parents):
            if parent.exists():
                break
            top = parent
        folder.mkdir(parents=True, exist_ok=True)
        return top

    def _remove_created(self) -> None:
        """Remove the folders :meth:`_make_folder` made, if they are still empty (a command that
        failed at its start leaves no folder behind)."""
        if self.created is None:
            return
        for folder in (Path(self.key), *Path(self.key).parents):
            with contextlib.suppress(OSError):
                folder.rmdir()  # only an empty folder
            if folder == self.created:
                break

    def _lock(self) -> int:
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            try:
                kernel = True
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    self._refuse(_read_record(fd))
                except OSError as error:
                    if error.errno not in _NO_FLOCK:
                        raise
                    kernel = False
                try:  # the holder may have released (removed) the file between our open and flock
                    same = os.path.samestat(os.stat(self.path), os.fstat(fd))
                except FileNotFoundError:
                    same = False
                if same:
                    self._check_previous(_read_record(fd), kernel)
                    self._write_record(fd)
                    return fd
            except BaseException:
                os.close(fd)
                raise
            os.close(fd)

    def _refuse(self, holder: dict[str, Any] | None) -> None:
        who = describe(holder) if holder else "a process that is still writing its record"
        pid = holder.get("pid") if holder else None
        stop = f" (or stop it: kill {pid})" if pid and holder.get("host") == socket.gethostname() else ""
        raise FolderInUse(
            f"{self.folder} is in use: another process writes this {self.what}, {who}; wait for it to "
            f"end{stop}, then run your command again, or choose another --out"
        )

    def _check_previous(self, record: dict[str, Any] | None, kernel: bool) -> None:
        """Refuse, or take over (with a line on stderr), the record a holder that did not release left."""
        if record is None:  # a fresh lock file, or a holder that released while we opened it
            return
        same_kernel = bool(record.get("boot_id")) and record.get("boot_id") == boot_id()
        if not kernel and _alive_here(record):
            self._refuse(record)
        if record and not same_kernel and record.get("host") != socket.gethostname():
            raise FolderInUse(
                f"{self.folder} is locked by {describe(record)}, which this host cannot check: if that run has "
                f"ended (or {record.get('host')} is gone), remove {self.folder / LOCK_NAME} and run your command "
                "again; otherwise wait for it, or choose another --out"
            )
        left = f"left by {describe(record)}" if record else "left half-written by a process"
        print(f"{self.folder}: took over the lock {left}, which is no longer running", file=sys.stderr)

    def _write_record(self, fd: int) -> None:
        record = {
            "pid": self.pid,
            "host": socket.gethostname(),
            "boot_id": boot_id(),
            "start": process_start(self.pid),
            "command": command_line(),
            "since": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(record) + "\n").encode(), 0)

    def drop(self) -> None:
        """One taker is done; the last one removes the lock file (before unlocking it) and closes it."""
        self.count -= 1
        if self.count > 0 or self.pid != os.getpid():
            return
        _HELD.pop(self.key, None)
        with contextlib.suppress(OSError):
            if os.path.samestat(os.stat(self.path), os.fstat(self.fd)):
                os.unlink(self.path)
        os.close(self.fd)
        self._remove_created()


class FolderLock:
    """The lock on ``folder`` (made if missing), held until :meth:`release`, the end of a ``with``
    block, the object's collection or the interpreter's exit, whichever comes first.

    Args:
        folder: the folder a command writes. what: what it is, for messages ("run folder").

    Raises:
        NotADirectoryError: ``folder`` is a file.
        FolderInUse: another live process holds the lock, or a holder on another host may.
    """

    def __init__(self, folder: str | os.PathLike, what: str = "folder"):
        folder = Path(folder)
        if folder.exists() and not folder.is_dir():
            raise NotADirectoryError(f"--out {folder} is a file, not a {what}; choose another --out")
        key = os.path.realpath(folder)
        held = _HELD.get(key)
        if held is None:
            held = _HELD[key] = _Held(folder, key, what)
        held.count += 1
        self.folder = folder
        self._release = weakref.finalize(self, held.drop)

    def release(self) -> None:
        """Let go of the lock (nothing if already released)."""
        self._release()

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _forget_in_child() -> None:
    """A forked child does not hold its parent's locks: close its copies, keep the parent's lock."""
    for held in _HELD.values():
        with contextlib.suppress(OSError):
            os.close(held.fd)
    _HELD.clear()


os.register_at_fork(after_in_child=_forget_in_child)
