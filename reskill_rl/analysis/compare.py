"""``reskill compare``: methods side by side, in the layout of the paper's Figure 5.

Run folders (any recipe's, ``reskill train --algo``) are grouped by task and method, read from
each folder's ``config.json`` (``task``; the method is the config's ``method``, or a label given
as ``LABEL=PATH``) and compared on ``metrics.csv``: success rate (share of evaluation
episodes, in [0, 1]) against env steps, mean and min-max band over seeds, one panel per task, and
a markdown table of final and best success and of the first env step at which the seeds' mean
success reaches 0.5 and 0.9.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from reskill_rl.analysis.learning_curves import METRICS, SUCCESS, success_over_seeds
from reskill_rl.analysis.results import _markdown_row, _rate, format_steps, plot_panels, task_order
from reskill_rl.training.runs import CONFIG

MARKS = (0.5, 0.9)
"""Success rates whose first env step the table gives."""

_PER_RUN = ("seed", "env_steps", "workers")
"""Settings that may differ between the seeds of one method."""


def split_label(path: str | Path) -> tuple[str | None, Path]:
    """``"LABEL=PATH"`` -> ``("LABEL", Path("PATH"))``; a plain path (or an existing folder whose name
    holds ``=``) -> ``(None, path)``."""
    text = str(path)
    label, sep, rest = text.partition("=")
    if not sep or Path(text).is_dir() or not label or not rest:
        return None, Path(text)
    return label, Path(rest)


def collect_runs(
    paths: Sequence[str | Path], read_config: Callable[[Path], object]
) -> dict[str, dict[str, list[Path]]]:
    """Task -> method -> run folders (by seed), ``read_config(run_dir)`` reading a run's config (its
    recipe's ``Config``, settings newer than the run at their defaults: the CLI's
    :func:`~reskill_rl.cli.recipes.config_from_run`): each path is a run folder (it holds ``config.json``
    and ``metrics.csv``) or a folder searched for run folders, optionally as ``LABEL=PATH``: its
    runs are then filed under the method ``LABEL`` instead of their algorithm's name (two variants
    of one algorithm, such as runs made before and after a fix, are otherwise averaged as seeds
    when their configs agree). Tasks come in the order of the results figure, methods by name.
    ``ValueError`` when two runs of one method and task differ in more than their seed and budget
    (they would be averaged as seeds) or when no run is found."""
    found: dict[Path, str | None] = {}
    for label, path in map(split_label, paths):
        if not path.is_dir():
            raise FileNotFoundError(f"no run folder {path}")
        for run_dir in [path] if (path / CONFIG).is_file() else sorted(p.parent for p in path.rglob(CONFIG)):
            found.setdefault(run_dir, label)
    runs: dict[str, dict[str, list[tuple[dict, Path]]]] = {}
    for run_dir, label in found.items():
        if not (run_dir / METRICS).is_file():
            continue
        config = read_config(run_dir)
        method = label or config.method
        runs.setdefault(config.task, {}).setdefault(method, []).append((config.to_dict(), run_dir))
    if not runs:
        raise ValueError(f"no run folder (config.json and metrics.csv) in {', '.join(map(str, paths))}")
    ordered: dict[str, dict[str, list[Path]]] = {}
    for task in task_order(runs):
        ordered[task] = {}
        for method, members in sorted(runs[task].items()):
            _check_same_settings(task, method, members)
            ordered[task][method] = [run_dir for _, run_dir in sorted(members, key=lambda m: m[0]["seed"])]
    return ordered


def _check_same_settings(task: str, method: str, members: list[tuple[dict, Path]]) -> None:
    first, first_dir = members[0]
    for config, run_dir in members[1:]:
        differs = sorted(k for k in set(first) | set(config) if k not in _PER_RUN and first.get(k) != config.get(k))
        if differs:
            raise ValueError(
                f"{task}/{method}: {first_dir} and {run_dir} differ in {differs}; compare them in separate calls"
            )


def compare_table(
    runs: dict[str, dict[str, list[Path]]], max_env_steps: int | None = None, metric: str = SUCCESS
) -> list[dict]:
    """One row per task and method, on the ``metric``'s success (the deterministic policy's or the
    training episodes', :func:`~reskill_rl.analysis.learning_curves.success_over_seeds`) at the
    evaluations at ``<= max_env_steps`` when given: ``task``, ``method``, ``seeds``, ``env_steps``
    (the evaluated env steps all seeds reached), ``final`` and ``final_range`` (success at that
    step: mean, and (min, max) over seeds), ``best`` (mean over seeds of each seed's best
    success) and ``first_at`` (mark -> first env step where the seeds' mean success is
    ``>= mark``, ``None`` if never)."""
    rows = []
    for task, methods in runs.items():
        for method, run_dirs in methods.items():
            steps, success, metrics = success_over_seeds(run_dirs, max_env_steps, metric)
            mean = success.mean(0)
            first_at = {}
            for mark in MARKS:
                hits = np.flatnonzero(mean >= mark - 1e-6)  # rates are stored from float32
                first_at[mark] = int(steps[hits[0]]) if hits.size else None
            rows.append(
                {
                    "task": task,
                    "method": method,
                    "seeds": len(run_dirs),
                    "env_steps": int(steps[-1]),
                    "final": float(mean[-1]),
                    "final_range": (float(success[:, -1].min()), float(success[:, -1].max())),
                    "best": float(np.mean([np.nanmax(m[metric]) for m in metrics])),
                    "first_at": first_at,
                }
            )
    return rows


def format_compare_table(rows: Sequence[dict]) -> str:
    """Rows of :func:`compare_table` as a GitHub markdown table (steps as ``420k``; never reached ``-``)."""
    header = ["task", "method", "seeds", "env steps", "final success (min-max)", "best success"]
    header += [f"first step at {mark:g}" for mark in MARKS]
    lines = [_markdown_row(header), _markdown_row(["---"] * len(header))]
    for row in rows:
        low, high = row["final_range"]
        cells = [
            row["task"],
            row["method"],
            str(row["seeds"]),
            format_steps(row["env_steps"]),
            f"{_rate(row['final'])} ({_rate(low)}-{_rate(high)})",
            _rate(row["best"]),
        ]
        cells += ["-" if row["first_at"][mark] is None else format_steps(row["first_at"][mark]) for mark in MARKS]
        lines.append(_markdown_row(cells))
    return "\n".join(lines)


def compare(
    paths: Sequence[str | Path],
    out_png: str | Path,
    read_config: Callable[[Path], object],
    max_env_steps: int | None = None,
    metric: str = SUCCESS,
    reps: int = 2_000,
) -> tuple[Path, str]:
    """The figure (one panel per task, written to ``out_png``) and the markdown table of the runs
    under ``paths`` (read by ``read_config``, :func:`collect_runs`; the table also written beside
    the figure, ``.md``), on the ``metric``'s success, every
    run cut at ``max_env_steps`` when given (methods compared at one budget when some trained
    longer); returns both."""
    runs = collect_runs(paths, read_config)
    figure = plot_panels(runs, out_png, max_env_steps=max_env_steps, metric=metric)
    table = format_compare_table(compare_table(runs, max_env_steps, metric))
    if max_env_steps is None:  # the final evaluations are at each run's end, not at a cut
        table += "\n\n" + final_statistics_section(runs, figure, reps)
    figure.with_suffix(".md").write_text(table + "\n")
    return figure, table


def final_statistics_section(runs: dict[str, dict[str, list[Path]]], figure: Path, reps: int) -> str:
    """The markdown of the final evaluations' statistics (:mod:`reskill_rl.analysis.statistics`)
    and rliable's performance profiles drawn beside ``figure`` (``<name>_profile.png``), on
    ``reps`` bootstrap resamples; a line
    saying why when there are none (rliable missing, or no run with a ``final_eval``)."""
    from reskill_rl.analysis import statistics

    try:
        rows, scores, left_out = statistics.final_statistics(runs, reps=reps)
    except ImportError as error:
        return f"(no final-evaluation statistics: {error})"
    parts = []
    if rows:
        parts.append(statistics.format_statistics(rows))
        profile = statistics.plot_performance_profiles(
            scores, figure.with_name(f"{figure.stem}_profile.png"), reps=reps
        )
        parts.append(f"performance profiles: {profile}")
    if left_out:
        parts.append(f"without a final evaluation (`reskill evaluate RUN --final`): {', '.join(left_out)}")
    return "\n\n".join(parts) if parts else "(no final evaluations)"
