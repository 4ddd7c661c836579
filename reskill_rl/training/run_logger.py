"""``RunLogger``: TorchRL's CSV logger (always) or its offline wandb logger, plus one ``metrics.csv``."""

from __future__ import annotations

import csv
from pathlib import Path

from reskill_rl.files import write_atomic, write_text_atomic


class RunLogger:
    """Scalars go to TorchRL's logger (``logs/`` for CSV, or an offline wandb run in the run folder);
    :meth:`row` appends one row to ``metrics_name`` (header from the first row's keys)."""

    def __init__(self, out: Path, backend: str, exp_name: str, metrics_name: str = "metrics.csv"):
        from torchrl.record.loggers import CSVLogger, WandbLogger

        if backend == "wandb":
            self.logger = WandbLogger(exp_name=exp_name, offline=True, save_dir=str(out), project="reskill_rl")
        elif backend == "csv":
            self.logger = CSVLogger(exp_name=exp_name, log_dir=str(out / "logs"))
        else:
            raise ValueError(f"logger must be 'csv' or 'wandb', got {backend!r}")
        self.path, self.backend = out / metrics_name, backend

    def scalars(self, values: dict[str, float], step: int) -> None:
        for name, value in values.items():
            self.logger.log_scalar(name, value, step=step)

    def trim(self, key: str, last: float) -> None:
        """Drop the ``metrics_name`` rows whose ``key`` exceeds ``last``, and the CSV logger's scalars
        logged at steps past ``last``: after a resume from a checkpoint at ``last`` (or a restart
        from nothing, ``last = -1``), what a killed run wrote past it would otherwise appear twice."""
        if self.backend == "csv":
            for path in sorted((Path(self.logger.experiment.log_dir) / "scalars").rglob("*.csv")):
                lines = path.read_text().splitlines(keepends=True)
                kept = [line for line in lines if float(line.split(",")[0]) <= last]
                if len(kept) < len(lines):
                    write_text_atomic(path, "".join(kept))
        if not self.path.exists():
            return
        with self.path.open(newline="") as handle:
            reader = csv.DictReader(handle)
            fields, rows = reader.fieldnames, [row for row in reader if float(row[key]) <= last]
        if fields is None:  # an empty file: the first row writes the header
            self.path.unlink()
            return

        def write(tmp: Path) -> None:
            with tmp.open("w", newline="") as handle:
                writer = csv.DictWriter(handle, fieldnames=fields)
                writer.writeheader()
                writer.writerows(rows)

        write_atomic(self.path, write)

    def row(self, values: dict[str, float]) -> None:
        new = not self.path.exists()
        with self.path.open("a", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(values))
            if new:
                writer.writeheader()
            writer.writerow(values)

    def close(self) -> None:
        experiment = getattr(self.logger, "experiment", None)
        if hasattr(experiment, "finish"):
            experiment.finish()
