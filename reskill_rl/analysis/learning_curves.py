"""Learning curves of ReSkill runs: success rate against env steps, mean and range over seeds."""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

METRICS = "metrics.csv"


def read_metrics(run_dir: str | Path, max_env_steps: int | None = None) -> dict[str, np.ndarray]:
    """``run_dir/metrics.csv`` as columns (``env_steps``, ``success_rate``, ``episode_return``,
    ``residual_weight``, ...), only the evaluations at ``<= max_env_steps`` when given (a run
    trained longer compared at another's budget); ``FileNotFoundError`` naming the file if it is
    missing."""
    path = Path(run_dir) / METRICS
    if not path.is_file():
        raise FileNotFoundError(f"no {METRICS} in {run_dir}: is it a ReSkill run folder?")
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    if max_env_steps is not None:
        rows = [row for row in rows if float(row["env_steps"]) <= max_env_steps]
    if not rows:
        raise ValueError(f"{path} has no evaluations yet" if max_env_steps is None else
                         f"{path} has no evaluations at or below {max_env_steps} env steps")
    return {key: np.array([float(row[key]) for row in rows]) for key in rows[0]}


def success_over_seeds(
    run_dirs: Sequence[str | Path], max_env_steps: int | None = None
) -> tuple[np.ndarray, np.ndarray, list[dict[str, np.ndarray]]]:
    """The runs' evaluations on the env steps all of them reached (and at most ``max_env_steps``):
    ``steps [T]``, ``success [runs, T]`` and each run's metrics up to ``max_env_steps``
    (:func:`read_metrics`)."""
    metrics = [read_metrics(d, max_env_steps) for d in run_dirs]
    length = min(len(m["env_steps"]) for m in metrics)
    return metrics[0]["env_steps"][:length], np.stack([m["success_rate"][:length] for m in metrics]), metrics


def plot_learning_curves(
    runs: Mapping[str, Sequence[str | Path]], out: str | Path, title: str = "", target: float | None = None
) -> Path:
    """One curve per label: the mean success rate over its run folders (one per seed), the band
    between the lowest and highest seed, and the residual weight ``w`` of the first run (dotted,
    right axis; runs without one, the baselines', draw none). Runs are compared on the env steps they share. Returns the PNG's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    weight_ax = ax.twinx()
    for label, dirs in runs.items():
        steps, success, metrics = success_over_seeds(dirs)
        (line,) = ax.plot(steps, success.mean(0), label=f"{label} ({len(dirs)} seed{'s' if len(dirs) > 1 else ''})")
        if len(dirs) > 1:
            ax.fill_between(steps, success.min(0), success.max(0), color=line.get_color(), alpha=0.2)
        if "residual_weight" in metrics[0]:  # ReSkill's runs; a baseline has no residual
            weight_ax.plot(steps, metrics[0]["residual_weight"][: len(steps)], ":", color=line.get_color(), alpha=0.6)
    if target is not None:
        ax.axhline(target, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("env steps")
    ax.set_ylabel("success rate (deterministic policy)")
    ax.set_ylim(-0.02, 1.02)
    weight_ax.set_ylabel("residual weight w (dotted)")
    weight_ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    ax.set_title(title)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
