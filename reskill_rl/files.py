"""Writing files so that a reader never sees half of one, and reading weights-only checkpoints.

Every file the package writes for later (checkpoints, models, configs, manifests, summaries) goes
through :func:`write_atomic`: it is written to ``<name>.tmp`` next to its destination and renamed
over it with ``os.replace`` only when whole. A process killed mid-write leaves at most the
``.tmp`` file (:func:`remove_stale_tmp` clears those on resume); a failed write (a full disk)
removes its ``.tmp`` and raises an ``OSError`` naming the destination.

Files that grow by lines (``metrics.csv``) are appended with :func:`append_whole`, a line whole or
not at all; a line cut by a crash of the machine is dropped on resume (:func:`drop_torn_last_line`).
"""

from __future__ import annotations

import errno
import json
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

TMP_SUFFIX = ".tmp"


def write_atomic(path: str | os.PathLike, write: Callable[[Path], Any]) -> Path:
    """Call ``write(tmp_path)``, then rename the temporary file to ``path``; returns ``path``.

    Raises:
        OSError: the write failed (e.g. ``ENOSPC``); the message names ``path``, the ``.tmp`` file
            is removed and an existing ``path`` is left as it was.
    """
    path = Path(path)
    tmp = path.with_name(path.name + TMP_SUFFIX)
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as error:
        tmp.unlink(missing_ok=True)
        raise OSError(error.errno, f"cannot write {path}: {error.strerror or error}") from error
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` through :func:`write_atomic`."""
    return write_atomic(path, lambda tmp: tmp.write_text(text))


def write_json_atomic(path: str | os.PathLike, payload: Any) -> Path:
    """Write ``payload`` as indented, key-sorted JSON through :func:`write_atomic`."""
    return write_text_atomic(path, json.dumps(payload, indent=2, sort_keys=True))


def save_torch_atomic(path: str | os.PathLike, payload: Any) -> Path:
    """``torch.save`` ``payload`` to ``path`` through :func:`write_atomic`."""
    import torch

    return write_atomic(path, lambda tmp: torch.save(payload, tmp))


def append_whole(path: str | os.PathLike, text: str) -> None:
    """Append ``text`` (whole lines) to ``path`` in one ``write`` (made if missing), or not at all.

    One ``O_APPEND`` write cannot be interleaved or cut by a kill of this process; a short or
    failed write (a full disk) is cut back to the file's previous end, so no half line stays.

    Raises:
        OSError: the write failed; the message names ``path``, which is as it was.
    """
    data = text.encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        end = os.fstat(fd).st_size
        try:
            written = os.write(fd, data)
            if written != len(data):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        except OSError as error:
            os.ftruncate(fd, end)
            raise OSError(error.errno, f"cannot append to {path}: {error.strerror or error}") from error
    finally:
        os.close(fd)


def drop_torn_last_line(path: str | os.PathLike) -> str | None:
    """Cut a last line without its newline (a write a crash or a full disk cut short) from ``path``;
    returns the dropped text, or ``None`` if the file ends whole (or is missing)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    if not data or data.endswith(b"\n"):
        return None
    keep = data.rfind(b"\n") + 1
    os.truncate(path, keep)
    return data[keep:].decode(errors="replace")


def remove_stale_tmp(folder: str | os.PathLike) -> list[Path]:
    """Delete the ``*.tmp`` files a killed process left directly in ``folder``; returns them."""
    stale = sorted(Path(folder).glob(f"*{TMP_SUFFIX}"))
    for path in stale:
        if path.is_file():
            path.unlink()
    return stale


def load_weights_only(
    path: str | os.PathLike, what: str, error: type[Exception] = ValueError, map_location: Any = "cpu"
) -> Any:
    """``torch.load(path, weights_only=True)``, its failures as one line of ``error`` naming ``what`` and ``path``.

    A file that holds pickled Python objects (a whole ``nn.Module``, a foreign training script's
    checkpoint) is refused without running any of its code; torch's several-paragraph message is
    cut to the class it refused.

    Raises:
        FileNotFoundError: no file at ``path``.
        error: the file is truncated, not a torch file, or not weights-only.
    """
    import pickle

    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no {what} at {path}")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as err:
        found = re.search(r"Unsupported global: GLOBAL (\S+)", str(err))
        holds = f" ({found.group(1)})" if found else ""
        raise error(
            f"cannot read {what} {path}: it holds pickled Python objects{holds}, not only weights; "
            "reskill_rl loads checkpoints with weights_only=True and does not run code from a file"
        ) from err
    except Exception as err:  # truncated zip, not a torch file: torch raises several types
        first_sentence = str(err).strip().split("\n")[0].split(". ")[0]  # torch adds paragraphs of advice
        raise error(
            f"cannot read {what} {path} (truncated or not a torch file): {type(err).__name__}: {first_sentence}"
        ) from err
