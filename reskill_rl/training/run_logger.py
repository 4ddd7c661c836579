"""``RunLogger``: every scalar into one ``scalars.csv`` (or TorchRL's offline wandb logger), plus ``metrics.csv``.

``scalars.csv`` has the header ``env_steps,key,value`` and one row per logged scalar
(``4000,hl/loss_objective,-0.0123``), written by :class:`ScalarsLogger`, a TorchRL
:class:`~torchrl.record.loggers.Logger`. Values are written as :func:`decimal` gives them: the
shortest decimal that reads back as the same float32, so ``0.9`` and not ``0.8999999761581421``.

Rows of both files are appended whole (:func:`~reskill_rl.files.append_whole`, a batch's scalars
in one ``write``); a crash of the machine or a full disk can still cut a last line, so
:meth:`RunLogger.trim` drops a cut last line before a resume trims the rows past its checkpoint.
:func:`read_scalars` reads ``scalars.csv`` or, in a run folder written before it, TorchRL's CSV
logger folder ``logs/<exp>/scalars/<key>.csv``; a resume of such a folder moves ``logs/`` into
``scalars.csv`` first (:func:`migrate_logs`).
"""

from __future__ import annotations

import csv
import io
import numbers
import shutil
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from torchrl.record.loggers import Logger

from reskill_rl.files import append_whole, drop_torn_last_line, write_atomic, write_text_atomic

SCALARS = "scalars.csv"
"""The run folder's scalars: ``env_steps,key,value`` rows."""

OLD_LOGS = "logs"
"""TorchRL's CSV logger folder of older run folders, ``logs/<exp>/scalars/<key>.csv`` (``step,value`` rows)."""


def decimal(value: Any) -> str:
    """``value`` as written to ``scalars.csv`` and ``metrics.csv``: an integer as itself, a number as
    the shortest decimal that reads back as the same float32 (``str(np.float32(x))``: ``0.9``,
    ``32.48637``, ``1e-07``), anything else (an empty cell) as ``str``."""
    if isinstance(value, bool | str) or value is None:
        return "" if value is None else str(value)
    if isinstance(value, numbers.Integral):
        return str(int(value))
    return str(np.float32(value))


def _drop_torn(path: Path) -> None:
    """Drop a last line of ``path`` cut mid-write, saying so on stderr: it would read as a row."""
    torn = drop_torn_last_line(path)
    if torn is not None:
        print(f"{path}: dropped its last line {torn!r}, cut off mid-write (by a crash or a full disk)", file=sys.stderr)


def scalar_lines(rows: Iterable[tuple[int, str, Any]]) -> str:
    """``(step, key, value)`` rows as lines of ``scalars.csv`` (no header)."""
    return "".join(f"{int(step)},{key},{decimal(value)}\n" for step, key, value in rows)


class ScalarsLogger(Logger):
    """A TorchRL logger of scalars only, into one file ``log_dir/scalars.csv`` (``env_steps,key,value``).

    Not TorchRL's ``CSVLogger``, which writes one file per scalar: a run logs some 30 keys, and a
    results store of a hundred runs became thousands of one-column files. :meth:`log_metrics` appends
    a batch's scalars in one whole-line write; :meth:`trim` is the resume's cut. Videos and
    histograms are not kept (``NotImplementedError``); hyperparameters are the run's ``config.json``.
    """

    def __init__(self, exp_name: str, log_dir: str | Path, step_name: str = "env_steps"):
        self.path = Path(log_dir) / SCALARS
        self.step_name = step_name
        super().__init__(exp_name=exp_name, log_dir=str(log_dir))

    def _create_experiment(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        return self.path

    def log_scalar(self, name: str, value: float, step: int | None = None) -> None:
        self.log_metrics({name: value}, step)

    def log_metrics(self, metrics: Mapping[str, Any], step: int | None = None, *, keys_sep: str = "/") -> dict:
        """Append one row per scalar of ``metrics`` (at ``step``, required), all in one write."""
        if step is None:
            raise ValueError(f"{self.path}: rows are keyed by {self.step_name}; give a step")
        values = {name: float(value) for name, value in metrics.items()}
        if any(bad in name for name in values for bad in ',"\n'):
            raise ValueError(f"{self.path}: a key may not hold a comma, quote or newline: {list(values)}")
        header = "" if self.path.is_file() and self.path.stat().st_size else f"{self.step_name},key,value\n"
        append_whole(self.path, header + scalar_lines((step, name, value) for name, value in values.items()))
        return values

    def trim(self, last: float) -> None:
        """Drop a torn last line (said on stderr), then the rows logged at steps past ``last``."""
        if not self.path.is_file():
            return
        _drop_torn(self.path)
        header, *lines = self.path.read_text().splitlines(keepends=True) or [""]
        kept = [line for line in lines if float(line.split(",", 1)[0]) <= last]
        if len(kept) < len(lines):
            write_text_atomic(self.path, header + "".join(kept))

    def log_video(self, name: str, video, step: int | None = None, **kwargs) -> None:
        raise NotImplementedError(
            f"{type(self).__name__} keeps scalars only; write a video with reskill evaluate --video"
        )

    def log_histogram(self, name: str, data: Sequence, **kwargs) -> None:
        raise NotImplementedError(f"{type(self).__name__} keeps scalars only")

    def log_hparams(self, cfg) -> None:
        """Nothing: a run folder's ``config.json`` holds its settings."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(exp_name={self.exp_name!r}, path={str(self.path)!r})"


def _old_scalar_files(run_dir: Path) -> dict[str, Path]:
    """Key -> file of TorchRL's CSV logger folder ``logs/<exp>/scalars/<key>.csv``; ``ValueError``
    if two experiment folders hold the same key."""
    found: dict[str, Path] = {}
    for folder in sorted((run_dir / OLD_LOGS).glob("*/scalars")):
        for path in sorted(folder.rglob("*.csv")):
            key = path.relative_to(folder).with_suffix("").as_posix()
            if key in found:
                raise ValueError(f"{run_dir}: scalar {key!r} is in both {found[key]} and {path}")
            found[key] = path
    return found


def read_scalars(run_dir: str | Path, keys: Iterable[str] | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """A run folder's logged scalars (only ``keys`` when given): key -> ``(steps [N] int64, values
    [N] float64)`` in the order logged, from ``scalars.csv`` or else the older ``logs/`` folder
    (:data:`OLD_LOGS`); ``{}`` if the run logged none (or logged to wandb)."""
    run_dir = Path(run_dir)
    wanted = None if keys is None else set(keys)
    rows: dict[str, tuple[list[int], list[float]]] = {}
    if (run_dir / SCALARS).is_file():
        with (run_dir / SCALARS).open(newline="") as handle:
            reader = csv.reader(handle)
            next(reader, None)  # the header
            for step, key, value in reader:
                if wanted is None or key in wanted:
                    steps, values = rows.setdefault(key, ([], []))
                    steps.append(int(float(step)))
                    values.append(float(value))
    else:
        for key, path in _old_scalar_files(run_dir).items():
            if wanted is None or key in wanted:
                with path.open(newline="") as handle:
                    pairs = [(int(float(step)), float(value)) for step, value in csv.reader(handle)]
                rows[key] = ([s for s, _ in pairs], [v for _, v in pairs])
    return {key: (np.array(steps, dtype=np.int64), np.array(values)) for key, (steps, values) in rows.items()}


def migrate_logs(run_dir: str | Path, step_name: str = "env_steps") -> bool:
    """Write an older run folder's ``logs/`` scalars as ``scalars.csv`` (per step, in step order,
    float32 decimals) and remove the scalar files, and ``logs/`` if nothing else is left in it;
    returns whether there was anything to move. A torn last line of a file is dropped first."""
    run_dir = Path(run_dir)
    files = _old_scalar_files(run_dir)
    if not files or (run_dir / SCALARS).exists():
        return False
    for path in files.values():
        _drop_torn(path)
    scalars = read_scalars(run_dir)
    rows = sorted(
        (
            (int(step), order, key, value)
            for order, (key, (steps, values)) in enumerate(scalars.items())
            for step, value in zip(steps, values, strict=True)
        ),
        key=lambda row: (row[0], row[1]),
    )
    write_text_atomic(run_dir / SCALARS, f"{step_name},key,value\n" + scalar_lines((s, k, v) for s, _, k, v in rows))
    for path in files.values():
        path.unlink()
    logs = run_dir / OLD_LOGS
    if not any(p.is_file() for p in logs.rglob("*")):
        shutil.rmtree(logs)
    return True


class RunLogger:
    """Scalars go to :class:`ScalarsLogger` (``scalars.csv``) or an offline wandb run in the run
    folder; :meth:`row` appends one row to ``metrics_name`` (header from the first row's keys)."""

    def __init__(
        self, out: Path, backend: str, exp_name: str, metrics_name: str = "metrics.csv", step_name: str = "env_steps"
    ):
        from torchrl.record.loggers import WandbLogger

        if backend == "wandb":
            self.logger = WandbLogger(exp_name=exp_name, offline=True, save_dir=str(out), project="reskill_rl")
        elif backend == "csv":
            migrate_logs(out, step_name)  # an older folder's logs/, resumed
            self.logger = ScalarsLogger(exp_name=exp_name, log_dir=out, step_name=step_name)
        else:
            raise ValueError(f"logger must be 'csv' or 'wandb', got {backend!r}")
        self.path, self.backend = Path(out) / metrics_name, backend

    def scalars(self, values: dict[str, float], step: int) -> None:
        if self.backend == "csv":
            self.logger.log_metrics(values, step=step)
            return
        for name, value in values.items():
            self.logger.log_scalar(name, value, step=step)

    def trim(self, key: str, last: float) -> None:
        """Drop the ``metrics_name`` rows whose ``key`` exceeds ``last``, and the scalars logged at
        steps past ``last``: after a resume from a checkpoint at ``last`` (or a restart from
        nothing, ``last = -1``), what a killed run wrote past it would otherwise appear twice.
        A last line cut mid-write is dropped first (and said so on stderr)."""
        if self.backend == "csv":
            self.logger.trim(last)
        if not self.path.exists():
            return
        _drop_torn(self.path)
        with self.path.open(newline="") as handle:
            reader = csv.DictReader(handle)
            fields, rows = reader.fieldnames, [row for row in reader if float(row[key]) <= last]
        if fields is None or not rows:  # nothing kept: the first row writes the header, with today's columns
            self.path.unlink()
            return

        def write(tmp: Path) -> None:
            with tmp.open("w", newline="") as handle:
                writer = csv.DictWriter(handle, fieldnames=fields)
                writer.writeheader()
                writer.writerows(rows)

        write_atomic(self.path, write)

    def row(self, values: dict[str, float]) -> None:
        """Append ``values`` as one row (after the header, for the first), whole or not at all;
        numbers as :func:`decimal` writes them."""
        text = io.StringIO(newline="")
        writer = csv.DictWriter(text, fieldnames=list(values))
        if not self.path.exists():
            writer.writeheader()
        writer.writerow({key: decimal(value) for key, value in values.items()})
        append_whole(self.path, text.getvalue())

    def close(self) -> None:
        experiment = getattr(self.logger, "experiment", None)
        if hasattr(experiment, "finish"):
            experiment.finish()
