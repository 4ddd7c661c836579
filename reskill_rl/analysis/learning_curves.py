"""Learning curves of ReSkill runs: success rate against env steps, mean and range over seeds."""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reskill_rl.training.run_logger import SCALARS, read_scalars

METRICS = "metrics.csv"

TRAIN_KEY = "train/success_rate"
"""The logged scalar of the training episodes' success, one value per batch that ended an episode."""

SUCCESS = "success_rate"
"""``metrics.csv``'s success: the deterministic policy's, on the seeded evaluation episodes."""

TRAIN_SUCCESS = "train_success_rate"
"""The exploring policy's success, on the training episodes (what the paper's curves show: the
reference code logs only training episodes): at each evaluation's env step, the mean of the
``train/success_rate`` the run logged per batch since the evaluation before (:func:`read_metrics`
with ``train_success=True``); NaN where no batch ended an episode (the evaluation at 0 steps)."""

NO_BAND = "no committed seeds of this task and setting to compare to"
"""The legend line of a run drawn against the committed seeds (``expect_band``) that have none of its setting."""

SUCCESS_LABELS = {SUCCESS: "success rate (deterministic policy)", TRAIN_SUCCESS: "success rate (training episodes)"}


@dataclass(frozen=True)
class SeedBand:
    """The committed seeds' band behind a new run's curve (:mod:`~reskill_rl.analysis.seed_bands` makes
    it): the seeds of one task and method: ``setting`` (their results folder), ``seeds`` (how many),
    ``env_steps [T]`` (the evaluations all of them reached) and ``mean``, ``low``, ``high`` ``[T]``,
    the mean, lowest and highest success rate over the seeds."""

    task: str
    method: str
    skills: str
    setting: str
    seeds: int
    env_steps: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray

    @property
    def label(self) -> str:
        return f"committed seeds ({self.seeds}): mean, min-max"


def read_metrics(
    run_dir: str | Path, max_env_steps: int | None = None, train_success: bool = False
) -> dict[str, np.ndarray]:
    """``run_dir/metrics.csv`` as columns (``env_steps``, ``success_rate``, ``episode_return``,
    ``residual_weight``, ...), only the evaluations at ``<= max_env_steps`` when given (a run
    trained longer compared at another's budget), plus :data:`TRAIN_SUCCESS` if
    ``train_success``; ``FileNotFoundError`` naming the file if it is missing."""
    path = Path(run_dir) / METRICS
    if not path.is_file():
        raise FileNotFoundError(f"no {METRICS} in {run_dir}: is it a ReSkill run folder?")
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    if max_env_steps is not None:
        rows = [row for row in rows if float(row["env_steps"]) <= max_env_steps]
    if not rows:
        raise ValueError(
            f"{path} has no evaluations yet"
            if max_env_steps is None
            else f"{path} has no evaluations at or below {max_env_steps} env steps"
        )
    metrics = {key: np.array([float(row[key]) for row in rows]) for key in rows[0]}
    if train_success:
        metrics[TRAIN_SUCCESS] = _train_success_at(run_dir, metrics["env_steps"])
    return metrics


def _train_success_at(run_dir: str | Path, eval_steps: np.ndarray) -> np.ndarray:
    """:data:`TRAIN_SUCCESS` ``[T]`` at ``eval_steps [T]``, from the run's logged
    ``train/success_rate`` (:func:`~reskill_rl.training.run_logger.read_scalars`: ``scalars.csv``,
    or an older folder's ``logs/``; one row per batch that ended an episode, or per window of a
    stored run, :mod:`~reskill_rl.analysis.results_store`)."""
    logged = read_scalars(run_dir, [TRAIN_KEY]).get(TRAIN_KEY)
    if logged is None:
        raise FileNotFoundError(
            f"{run_dir}: no {TRAIN_KEY} logged (in {SCALARS} or logs/*/scalars/{TRAIN_KEY}.csv): the "
            "training success needs the csv logger's scalars"
        )
    steps, rates = logged
    out = np.full(len(eval_steps), np.nan)
    for i, step in enumerate(eval_steps):
        after = eval_steps[i - 1] if i else -np.inf
        window = rates[(steps > after) & (steps <= step)]
        if window.size:
            out[i] = window.mean()
    return out


def success_over_seeds(
    run_dirs: Sequence[str | Path], max_env_steps: int | None = None, metric: str = SUCCESS
) -> tuple[np.ndarray, np.ndarray, list[dict[str, np.ndarray]]]:
    """The runs' evaluations on the env steps all of them reached (and at most ``max_env_steps``):
    ``steps [T]``, ``success [runs, T]`` (``metric``: :data:`SUCCESS` or :data:`TRAIN_SUCCESS`)
    and each run's metrics up to ``max_env_steps`` (:func:`read_metrics`)."""
    if metric not in SUCCESS_LABELS:
        raise ValueError(f"no success metric {metric!r}; one of {list(SUCCESS_LABELS)}")
    metrics = [read_metrics(d, max_env_steps, train_success=metric == TRAIN_SUCCESS) for d in run_dirs]
    length = min(len(m["env_steps"]) for m in metrics)
    return metrics[0]["env_steps"][:length], np.stack([m[metric][:length] for m in metrics]), metrics


def plot_learning_curves(
    runs: Mapping[str, Sequence[str | Path]],
    out: str | Path,
    title: str = "",
    target: float | None = None,
    band: SeedBand | None = None,
    expect_band: bool = False,
) -> Path:
    """One curve per label: the mean success rate over its run folders (one per seed), the band
    between the lowest and highest seed, and the residual weight ``w`` of the first run (dotted,
    right axis; runs without one, the baselines', draw none). Runs are compared on the env steps they
    share. Behind them, the committed seeds' ``band`` (:class:`SeedBand`,
    grey, up to the runs' last evaluation) when given; without one, ``expect_band`` adds a legend
    line saying there is nothing to compare to. Returns the PNG's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(7, 4.2))
    weight_ax = ax.twinx()
    last_step = 0.0
    for label, dirs in runs.items():
        steps, success, metrics = success_over_seeds(dirs)
        last_step = max(last_step, float(steps[-1]))
        (line,) = ax.plot(steps, success.mean(0), label=f"{label} ({len(dirs)} seed{'s' if len(dirs) > 1 else ''})")
        if len(dirs) > 1:
            ax.fill_between(steps, success.min(0), success.max(0), color=line.get_color(), alpha=0.2)
        if "residual_weight" in metrics[0]:  # ReSkill's runs; a baseline has no residual
            weight_ax.plot(steps, metrics[0]["residual_weight"][: len(steps)], ":", color=line.get_color(), alpha=0.6)
    if target is not None:
        ax.axhline(target, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("env steps")
    ax.set_ylabel(SUCCESS_LABELS[SUCCESS])
    ax.set_ylim(-0.02, 1.02)
    weight_ax.set_ylabel("residual weight w (dotted)")
    weight_ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if band is not None:
        handles.insert(0, _draw_band(ax, band, last_step))
        labels.insert(0, band.label)
    elif expect_band:
        handles.append(Line2D([], [], linestyle="none"))
        labels.append(NO_BAND)
    ax.legend(handles, labels, loc="upper left")
    ax.set_title(title)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _draw_band(ax, band: SeedBand, last_step: float) -> tuple:
    """``band`` on ``ax`` up to ``last_step`` env steps, under the runs' curves: the min-max range
    (grey fill) and the mean (dashed); returns both, one legend entry."""
    keep = band.env_steps <= last_step
    fill = ax.fill_between(
        band.env_steps[keep], band.low[keep], band.high[keep], color="0.6", alpha=0.3, lw=0, zorder=0.5
    )
    (mean,) = ax.plot(band.env_steps[keep], band.mean[keep], color="0.35", ls="--", lw=1, zorder=0.6)
    return fill, mean
