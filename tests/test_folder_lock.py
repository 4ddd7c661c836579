"""One writer per run folder and per dataset, and appends that cannot tear (docs/reliability.md).

The two-writer cases run the first writer as a real ``reskill`` subprocess and the second in this
process (``main``), so the second one's time is the command's own, not the package's import.
"""

from __future__ import annotations

import csv
import errno
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_reliability import BLOCK, TINY_RESKILL, run_cli

from reskill_rl import folder_lock
from reskill_rl.files import append_whole
from reskill_rl.folder_lock import LOCK_NAME, FolderInUse, FolderLock, boot_id, process_start
from reskill_rl.training.checkpoints import has_checkpoint

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]), OMP_NUM_THREADS="1")
RARE_CHECKPOINTS = TINY_RESKILL.replace("checkpoint_every: 200", "checkpoint_every: 100000")  # none before the end
COLLECT = ["collect", "--env", BLOCK, "--controllers", "push", "--workers", "1"]


def start(argv, err_path: Path) -> subprocess.Popen:
    """``reskill ARGV`` in a subprocess, its stderr to ``err_path``."""
    with err_path.open("w") as err:
        return subprocess.Popen(
            [sys.executable, "-m", "reskill_rl.cli", *map(str, argv)], env=ENV, stdout=subprocess.DEVNULL, stderr=err
        )


def wait_for_lock(folder: Path, proc: subprocess.Popen, timeout: float = 120) -> dict:
    """The holder record of ``folder``'s lock once ``proc`` has written it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            record = json.loads((folder / LOCK_NAME).read_text())
            if record.get("pid") == proc.pid:
                return record
        except (OSError, ValueError):
            pass
        time.sleep(0.1)
    raise AssertionError(f"no lock of pid {proc.pid} in {folder} (exit {proc.poll()})")


def write_record(folder: Path, **record) -> Path:
    """A lock file left by a holder that did not release it (not flocked by anyone)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    path.write_text(json.dumps({"command": "reskill train --out x", "since": "2026-01-01T00:00:00+00:00", **record}))
    return path


def steps(out: Path) -> list[int]:
    with (out / "metrics.csv").open(newline="") as handle:
        return [int(row["env_steps"]) for row in csv.DictReader(handle)]


# -- the two-terminal sequence ------------------------------------------------------------
def test_a_second_train_on_a_live_run_folder_is_refused_and_the_first_finishes_alone(tmp_path, capsys):
    """``reskill train --task ... --out x``, then, before its first checkpoint, ``reskill train
    --resume x``: the second exits 2 in one line naming the holder; the first ends with its rows once."""
    (tmp_path / "tiny.yaml").write_text(RARE_CHECKPOINTS)
    out = tmp_path / "x"
    first = start(
        ["train", "--task", "slippery_push", "--env-steps", 1000, "--seed", 0, "--workers", 1]
        + ["--config", tmp_path / "tiny.yaml", "--out", out],
        tmp_path / "first.err",
    )
    try:
        wait_for_lock(out, first)
        assert not has_checkpoint(out)
        began = time.monotonic()
        code, err = run_cli(["train", "--resume", out], capsys)
        took = time.monotonic() - began
        assert code == 2 and took < 5, (code, took, err)
        line = err.splitlines()[-1]
        assert line.startswith(f"reskill train: error: {out} is in use"), line
        for words in (f"pid {first.pid}", f"host {socket.gethostname()}", "--task slippery_push", "since "):
            assert words in line, line
        assert f"kill {first.pid}" in line and "choose another --out" in line
        while not (out / "metrics.csv").exists() and first.poll() is None:  # its first evaluation
            time.sleep(0.1)
        code, err = run_cli(["compare", out, "--out", tmp_path / "compare.png"], capsys)  # readers take no lock
        assert code == 0, err
        assert first.wait(timeout=240) == 0, (tmp_path / "first.err").read_text()[-2000:]
    finally:
        first.kill()
    assert steps(out) == [0, 200, 400, 600, 800, 1000]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env_steps"] == 1000 and summary["seed"] == 0
    assert not (out / LOCK_NAME).exists()


def test_a_lock_left_by_a_killed_writer_is_taken_over(tmp_path, capsys):
    (tmp_path / "tiny.yaml").write_text(RARE_CHECKPOINTS)
    out = tmp_path / "x"
    argv = ["train", "--task", "slippery_push", "--workers", 1, "--config", tmp_path / "tiny.yaml", "--out", out]
    first = start([*argv, "--env-steps", 100000], tmp_path / "first.err")
    try:
        wait_for_lock(out, first)
        while not (out / "config.json").exists() and first.poll() is None:  # the run has begun writing
            time.sleep(0.05)
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=60)
    finally:
        first.kill()
    assert (out / LOCK_NAME).exists()  # nothing could remove it
    code, err = run_cli(["train", "--resume", out, "--env-steps", 200], capsys)
    assert code == 0, err
    assert f"{out}: took over the lock left by pid {first.pid}" in err and "no longer running" in err, err
    assert "starting from the beginning" in err and steps(out) == [0, 200] and not (out / LOCK_NAME).exists()


def test_two_collections_into_one_dataset_folder(tmp_path, capsys):
    out = tmp_path / "data"
    first = start([*COLLECT, "--episodes", 400, "--out", out], tmp_path / "first.err")
    try:
        wait_for_lock(out, first)
        code, err = run_cli([*COLLECT, "--episodes", 400, "--out", out, "--resume"], capsys)
        assert code == 2 and f"{out} is in use" in err and f"pid {first.pid}" in err, err
        assert "this dataset folder" in err and "`python -m reskill_rl.cli collect" in err, err
    finally:
        first.kill()
        first.wait(timeout=60)


# -- stale locks: a reused pid, a reboot, another host --------------------------------------------
def test_a_lock_whose_pid_is_alive_but_another_process_is_taken_over(tmp_path, capsys):
    """The node rebooted (another boot id), or the pid was reused (another start time): the kernel
    holds no lock on the file, so it is stale even though its pid names a live process."""
    me = os.getpid()
    write_record(tmp_path, pid=me, host=socket.gethostname(), boot_id="a-boot-before-the-reboot", start="1")
    with FolderLock(tmp_path, "run folder"):
        assert json.loads((tmp_path / LOCK_NAME).read_text())["start"] == process_start(me)
    assert f"took over the lock left by pid {me}" in capsys.readouterr().err
    assert not (tmp_path / LOCK_NAME).exists()


def test_without_flock_the_record_decides(tmp_path, capsys, monkeypatch):
    """A filesystem without ``flock``: a live holder (same boot, pid and start) is refused, the
    same pid with another start time (reused) is taken over."""

    def no_flock(fd, operation):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(folder_lock.fcntl, "flock", no_flock)
    sleeper = subprocess.Popen(["sleep", "60"])
    try:
        here = {"pid": sleeper.pid, "host": socket.gethostname(), "boot_id": boot_id()}
        write_record(tmp_path, **here, start=process_start(sleeper.pid))
        with pytest.raises(FolderInUse, match=f"is in use: .* pid {sleeper.pid} on host"):
            FolderLock(tmp_path, "run folder")
        write_record(tmp_path, **here, start="1")
        FolderLock(tmp_path, "run folder").release()
        assert f"took over the lock left by pid {sleeper.pid}" in capsys.readouterr().err
    finally:
        sleeper.kill()
        sleeper.wait()


def test_a_lock_held_on_another_host_is_refused_until_its_file_is_removed(tmp_path, capsys):
    out = tmp_path / "data"
    path = write_record(out, pid=4242, host="node7", boot_id="node7-boot", start="99")
    before = path.read_text()
    code, err = run_cli([*COLLECT, "--episodes", 2, "--out", out], capsys)
    assert code == 2 and f"{out} is locked by pid 4242 on host node7" in err, err
    assert f"remove {out / LOCK_NAME} and run your command again" in err
    assert path.read_text() == before and sorted(p.name for p in out.iterdir()) == [LOCK_NAME]
    path.unlink()  # the user's deliberate take-over: node7 is gone
    code, err = run_cli([*COLLECT, "--episodes", 2, "--out", out], capsys)
    assert code == 0 and "took over" not in err and not path.exists()


# -- the lock's own life ----------------------------------------------------------------------------
def test_a_command_that_fails_at_its_start_leaves_no_folder(tmp_path, capsys):
    code, err = run_cli(["train", "--resume", tmp_path / "a" / "nowhere"], capsys)
    assert code == 2 and "nothing to resume" in err and not (tmp_path / "a").exists()


def test_nested_locks_in_one_process_share_one(tmp_path):
    outer = FolderLock(tmp_path / "run", "run folder")
    with FolderLock(tmp_path / "run", "run folder"):
        pass
    assert (tmp_path / "run" / LOCK_NAME).exists()
    outer.release()
    outer.release()  # twice: nothing
    assert not (tmp_path / "run").exists()  # made by the lock, empty: removed with it


def test_a_file_is_not_a_folder_to_lock(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(NotADirectoryError, match="is a file, not a run folder"):
        FolderLock(tmp_path / "f", "run folder")


# -- appends that cannot tear ---------------------------------------------------------------------
def test_a_torn_last_line_is_dropped_before_the_resume_trims(tmp_path, capsys):
    """The issue's torn row (half a row, no newline) at the end of ``metrics.csv`` and of
    ``scalars.csv``: the resume says so and drops them; every row parses, steps increase."""
    (tmp_path / "tiny.yaml").write_text(TINY_RESKILL)
    out = tmp_path / "x"
    argv = ["train", "--task", "slippery_push", "--workers", 1, "--config", tmp_path / "tiny.yaml", "--out", out]
    assert run_cli([*argv, "--env-steps", 400], capsys)[0] == 0
    with (out / "metrics.csv").open("a") as handle:
        handle.write("400,0.1,8.899999,,")
    scalar = out / "scalars.csv"
    with scalar.open("a") as handle:
        handle.write("400,eval/success_rate,0.")
    code, err = run_cli(["train", "--resume", out, "--env-steps", 600], capsys)
    assert code == 0, err
    assert f"{out / 'metrics.csv'}: dropped its last line '400,0.1,8.899999,,', cut off mid-write" in err, err
    assert f"{scalar}: dropped its last line '400,eval/success_rate,0.'" in err
    with (out / "metrics.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert all(None not in row and None not in row.values() for row in rows)  # no field too many or missing
    [float(value) for row in rows for value in row.values()]  # every field a number
    assert [int(row["env_steps"]) for row in rows] == [0, 200, 400, 600]
    evals = [line.split(",")[0] for line in scalar.read_text().splitlines() if ",eval/success_rate," in line]
    assert evals == ["0", "200", "400", "600"]


def test_an_append_that_fails_leaves_the_file_as_it_was(tmp_path, monkeypatch):
    path = tmp_path / "metrics.csv"
    path.write_bytes(b"env_steps\r\n0\r\n")
    write = os.write

    def half_then_full(fd, data):  # a disk that fills up in the middle of the row
        write(fd, data[: len(data) // 2])
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "write", half_then_full)
    with pytest.raises(OSError, match=f"cannot append to {path}: No space left on device"):
        append_whole(path, "200\r\n")
    monkeypatch.undo()
    assert path.read_bytes() == b"env_steps\r\n0\r\n"
    append_whole(path, "200\r\n")
    assert path.read_bytes() == b"env_steps\r\n0\r\n200\r\n"
