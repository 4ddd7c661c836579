"""The committed seeds' band, shipped with the package: what a normal run of a task and setting looks like.

``reskill quickstart`` and ``reskill train`` draw a run's learning curve over the band of the
results store's seeds of the same task and setting (:mod:`~reskill_rl.analysis.figure5`'s Figure 5
methods, finished runs only): per evaluated env step, the mean, lowest and highest success rate
over the seeds. An installed package has no ``benchmarks/results``, so the bands are a generated
file of the package, :data:`BANDS` (``python benchmarks/plot_results.py`` writes it; a test holds it
to the store). A run finds its band by task, method (``reskill``, ``sac``, ...) and skill model
(:func:`skills_of`); any other setting, the budget included, may differ.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from reskill_rl.analysis.figure5 import figure5_setting, finished_curves, finished_runs
from reskill_rl.analysis.learning_curves import SeedBand, plot_learning_curves
from reskill_rl.envs.registration import task_named

BANDS = Path(__file__).resolve().parents[1] / "assets" / "seed_bands.csv"
"""The shipped bands (package data, ``reskill_rl/assets/``)."""

COLUMNS = ("task", "method", "skills", "setting", "seeds", "env_steps", "mean", "min", "max")
"""One row per band and evaluated env step; success rates to 4 decimals."""


def skills_of(config: Mapping) -> str:
    """The skill model a run's config (``config.json``'s fields) trains on: its ``skills``, the
    task's default (:class:`~reskill_rl.envs.registration.Task`) where that is ``None``, and ``""``
    for a recipe without skills (PPO, SAC, HAC, the behaviour prior)."""
    if "skills" not in config:
        return ""
    return str(config["skills"] or task_named(config["task"]).skills or "")


def seed_bands(root: str | Path, methods: Sequence[str]) -> list[SeedBand]:
    """The band of every Figure 5 task and each of ``methods`` with a finished run under ``root``
    (:func:`~reskill_rl.analysis.figure5.finished_runs`), at its full length. ``ValueError`` when
    the seeds of one band name different skill models."""
    bands = []
    for task, task_runs in finished_runs(root, methods).items():
        for method, run_dirs in task_runs.items():
            skills = {skills_of(json.loads((d / "config.json").read_text())) for d in run_dirs}
            if len(skills) > 1:
                raise ValueError(f"{task}/{method}: the seeds were trained on different skills {sorted(skills)}")
            steps, success = finished_curves(run_dirs)
            setting = figure5_setting(task, method)
            bands.append(SeedBand(task, method, skills.pop(), setting, len(run_dirs), steps, *_mean_low_high(success)))
    return bands


def _mean_low_high(success: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``success [seeds, T]`` -> its mean, min and max over seeds, ``[T]`` each, rounded as the file keeps them."""
    return tuple(np.round(stat(success, axis=0), 4) for stat in (np.mean, np.min, np.max))


def format_bands(bands: Sequence[SeedBand]) -> str:
    """``bands`` as the text of :data:`BANDS`: a CSV of :data:`COLUMNS`."""
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(COLUMNS)
    for band in bands:
        for i, step in enumerate(band.env_steps):
            stats = (f"{band.mean[i]:.4f}", f"{band.low[i]:.4f}", f"{band.high[i]:.4f}")
            writer.writerow((band.task, band.method, band.skills, band.setting, band.seeds, int(step), *stats))
    return text.getvalue()


def write_seed_bands(root: str | Path, methods: Sequence[str], path: str | Path = BANDS) -> Path:
    """Write the bands of the store ``root`` (:func:`seed_bands`) to ``path``; returns it."""
    path = Path(path)
    path.write_text(format_bands(seed_bands(root, methods)))
    return path


def read_seed_bands(path: str | Path = BANDS) -> list[SeedBand]:
    """The bands of a file :func:`format_bands` wrote, in its order."""
    with Path(path).open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for row in rows:
        groups.setdefault((row["task"], row["method"], row["skills"]), []).append(row)
    bands = []
    for (task, method, skills), group in groups.items():
        columns = {key: np.array([float(row[key]) for row in group]) for key in ("env_steps", "mean", "min", "max")}
        setting, seeds = group[0]["setting"], int(group[0]["seeds"])
        bands.append(
            SeedBand(
                task,
                method,
                skills,
                setting,
                seeds,
                columns["env_steps"].astype(np.int64),
                columns["mean"],
                columns["min"],
                columns["max"],
            )
        )
    return bands


def committed_band(task: str, method: str, skills: str, path: str | Path = BANDS) -> SeedBand | None:
    """The band of ``task``, ``method`` and ``skills`` (:func:`skills_of`) in ``path``; ``None``
    when the store has no finished seeds of that setting (a custom recipe, skills of one's own)."""
    return next((b for b in read_seed_bands(path) if (b.task, b.method, b.skills) == (task, method, skills)), None)


def plot_against_seeds(
    run_dir: str | Path,
    out_png: str | Path,
    config: Mapping,
    method: str,
    label: str,
    title: str = "",
    path: str | Path = BANDS,
) -> Path:
    """The learning curve of the run in ``run_dir`` (``label``), over the committed band of its
    task and setting (``config``: its ``config.json`` fields; ``method``: its recipe's name for
    it, ``config.method``), or, without one, with a legend line saying there is none to compare
    to. Returns the PNG's path."""
    band = committed_band(config["task"], method, skills_of(config), path)
    return plot_learning_curves({label: [run_dir]}, out_png, title, band=band, expect_band=True)
