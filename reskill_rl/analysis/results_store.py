"""The results store, ``benchmarks/results/<task>/<setting>/seed<N>/``: run folders kept small enough for git.

A stored run folder holds :data:`STORE_FILES`: ``config.json``, ``metrics.csv``, ``summary.json``
and ``scalars.csv``, whose scalars are per-key means over windows of :data:`WINDOW` env steps (a
run's own ``scalars.csv`` outside the store keeps every batch). The checkpoint (``checkpoint/``,
or a format-1 ``checkpoint.pt`` with its ``replay_buffer/``) stays only where it is needed: the
:data:`HEADLINE` runs (the README's figure, which a reader may resume or evaluate) and unfinished
runs (no ``summary.json``), which the next session resumes.
:func:`slim_run` makes a folder so, from either log format (it is how the store was converted and
how ``benchmarks/learning_curves.py`` ends a run); :func:`store_bytes` is what the store takes in
the tree (``tests/test_results_store.py`` holds it to :data:`MAX_BYTES`).
"""

from __future__ import annotations

import csv
import io
import json
import re
import shutil
import subprocess
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from reskill_rl.files import TMP_SUFFIX, write_json_atomic, write_text_atomic
from reskill_rl.folder_lock import LOCK_NAME, FolderLock
from reskill_rl.training.run_logger import SCALARS, decimal, read_scalars, scalar_lines

WINDOW = 20_000
"""Env steps per window of a stored ``scalars.csv``, windows ``(k * WINDOW, (k + 1) * WINDOW]``: the
evaluation interval, evaluations on its multiples. So a window's mean of ``train/success_rate`` is
what ``reskill compare --success train`` draws at the evaluation ending it, and, every batch size
dividing it, every window holds as many batches, so a mean over whole windows is the batches' mean
(10,000 would hold 2 or 3 batches of 4,000 and move those means by up to 0.03)."""

STORE_FILES = ("config.json", "metrics.csv", "summary.json", SCALARS)
"""What every stored run folder holds (``summary.json`` once finished)."""

CHECKPOINTS = ("checkpoint", "checkpoint.pt", "replay_buffer", "replay_buffer.prev")
"""A run's checkpoint, either format (:mod:`reskill_rl.training.checkpoints`): kept or removed together."""

HEADLINE = tuple(
    f"{run}/seed{seed}"
    for run in ("slippery_push/block", "table_cleanup/block", "pyramid_stack/block", "complex_hook/hook")
    for seed in (0, 1, 2)
)
"""``task/setting/seed<N>`` of the runs whose checkpoints the store keeps once finished."""

MAX_BYTES = 20_000_000
"""The most the store may take in the tree (tracked and untracked files, git-ignored ones not counted)."""


def run_name(run_dir: str | Path) -> str:
    """``task/setting/seed<N>``: the last three parts of a run folder's path."""
    return "/".join(Path(run_dir).resolve().parts[-3:])


def awaits_final_eval(run_dir: str | Path) -> bool:
    """A finished run (``summary.json``) whose summary has no ``final_eval`` yet: its checkpoint is
    what ``reskill evaluate RUN --final`` reads it from (``benchmarks/final_eval.py``)."""
    summary = Path(run_dir) / "summary.json"
    return summary.is_file() and "final_eval" not in json.loads(summary.read_text())


def allowed(run_dir: str | Path) -> set[str]:
    """The file names a stored run folder may hold: :data:`STORE_FILES`, and the checkpoint for
    a :data:`HEADLINE` run, an unfinished one (no ``summary.json``: a later session resumes it) or
    one awaiting its final evaluation (:func:`awaits_final_eval`), which then drops it."""
    run_dir = Path(run_dir)
    keep_checkpoint = (
        run_name(run_dir) in HEADLINE or not (run_dir / "summary.json").is_file() or awaits_final_eval(run_dir)
    )
    return set(STORE_FILES) | (set(CHECKPOINTS) if keep_checkpoint else set())


def bin_scalars(
    scalars: Mapping[str, tuple[np.ndarray, np.ndarray]], window: int = WINDOW
) -> list[tuple[int, str, float]]:
    """``(step, key, mean)`` rows: per key, the mean of its values in each window ``(k * window,
    (k + 1) * window]`` (step 0 is its own), at the last step it was logged in the window; rows in
    step order, keys in the order of ``scalars`` within a step."""
    rows = []
    for order, (key, (steps, values)) in enumerate(scalars.items()):
        steps, values = np.asarray(steps, dtype=np.int64), np.asarray(values, dtype=np.float64)
        windows = -(-steps // window)  # ceil: (k * window, (k + 1) * window] -> k + 1
        for k in np.unique(windows):
            inside = windows == k
            rows.append((int(steps[inside].max()), order, key, float(values[inside].mean())))
    rows.sort(key=lambda row: (row[0], row[1]))
    return [(step, key, value) for step, _, key, value in rows]


def decimal_cell(text: str) -> str:
    """One ``metrics.csv`` cell as :func:`~reskill_rl.training.run_logger.decimal` writes it: an
    integer stays one, a number becomes its float32's shortest decimal, anything else is kept."""
    try:
        return decimal(int(text))
    except ValueError:
        pass
    try:
        return decimal(float(text))
    except ValueError:
        return text


def decimal_metrics(path: str | Path) -> None:
    """Rewrite a ``metrics.csv`` with every number as :func:`decimal_cell` writes it (the same
    float32 values, columns and rows unchanged)."""
    path = Path(path)
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    text = io.StringIO(newline="")
    writer = csv.writer(text, lineterminator="\n")
    writer.writerows([rows[0], *([decimal_cell(cell) for cell in row] for row in rows[1:])] if rows else [])
    if text.getvalue() != path.read_text():
        write_text_atomic(path, text.getvalue())


RATES = ("final_success_rate", "best_success_rate")
"""The rates of ``summary.json`` taken from ``metrics.csv``'s rows, written as its decimals."""


def decimal_summary(path: str | Path) -> None:
    """Rewrite a ``summary.json``'s :data:`RATES` as :func:`~reskill_rl.training.run_logger.decimal`
    writes them (``0.55``, not float32's ``0.550000011920929``), the rest unchanged."""
    path = Path(path)
    summary = json.loads(path.read_text())
    rates = {key: float(decimal(summary[key])) for key in RATES if isinstance(summary.get(key), float)}
    if any(summary[key] != value for key, value in rates.items()):
        write_json_atomic(path, {**summary, **rates})


def slim_run(run_dir: str | Path, window: int = WINDOW, keep_checkpoint: bool = False) -> list[str]:
    """Make ``run_dir`` a stored run folder, under its lock: ``scalars.csv`` from either log format
    binned over ``window`` env steps (:func:`bin_scalars`; idempotent), ``metrics.csv`` and the
    summary's rates in decimals (:func:`decimal_metrics`, :func:`decimal_summary`), and everything
    removed but :data:`STORE_FILES`, the checkpoint and replay buffers where :func:`allowed` keeps
    the checkpoint (or ``keep_checkpoint``), and the ``*.tmp`` of a write under way. Returns the
    names removed (a folder's with a ``/``).

    Raises:
        FolderInUse: a process (a training run) holds the folder.
    """
    run_dir = Path(run_dir)
    if not (run_dir / "metrics.csv").is_file():
        raise FileNotFoundError(f"no metrics.csv in {run_dir}: not a run folder")
    with FolderLock(run_dir, "run folder"):
        binned = scalar_lines(bin_scalars(read_scalars(run_dir), window))
        write_text_atomic(run_dir / SCALARS, "env_steps,key,value\n" + binned)
        decimal_metrics(run_dir / "metrics.csv")
        if (run_dir / "summary.json").is_file():
            decimal_summary(run_dir / "summary.json")
        checkpoint = keep_checkpoint or CHECKPOINTS[0] in allowed(run_dir)
        removed = []
        for path in sorted(run_dir.iterdir()):
            name = path.name
            if name in STORE_FILES or name == LOCK_NAME or name.endswith(TMP_SUFFIX) or name.startswith(".checkpoint."):
                continue
            if checkpoint and name in CHECKPOINTS:
                continue
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
                name += "/"
            else:
                path.unlink()
            removed.append(name)
    return removed


def store_files(root: str | Path) -> list[Path]:
    """The files under ``root`` that git would keep: tracked and untracked ones, git-ignored ones
    (replay buffers, logs of a sweep, locks, ``*.tmp``) left out; without git, a walk that leaves
    out the same names."""
    root = Path(root)
    try:
        listed = subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard", "--", "."],
            cwd=root,
            capture_output=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        skip = re.compile(rf"(^|/)((\d{{4}}-)?replay_buffer[^/]*/|[^/]*\.tmp(/|$)|[^/]*\.log$|{re.escape(LOCK_NAME)}$)")
        paths = [p for p in root.rglob("*") if p.is_file() and not skip.search(p.relative_to(root).as_posix())]
    else:
        paths = [root / name for name in dict.fromkeys(listed.decode().split("\0")) if name]
    return sorted(p for p in paths if p.is_file())  # a tracked file deleted from disk is not in the tree


def store_bytes(root: str | Path) -> int:
    """The size of :func:`store_files`, in bytes."""
    return sum(path.stat().st_size for path in store_files(root))
