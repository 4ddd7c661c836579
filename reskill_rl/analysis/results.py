"""Results of many ReSkill runs: a table per run and one figure with a panel per task.

A results folder holds run folders ``<root>/<task>/<setting>/seed<N>/`` as ``reskill train``
writes them; their ``metrics.csv`` (one row per evaluation, the first at env step 0, the untrained
policy) is read here, and one logged scalar (``scalars.csv``, or an older folder's ``logs/``).
Success rates are shares of evaluation episodes in [0, 1]; step counts are env (inner) steps.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from reskill_rl.analysis.learning_curves import SUCCESS, SUCCESS_LABELS, read_metrics, success_over_seeds
from reskill_rl.envs.registration import figure5_task_names, task_named, task_names
from reskill_rl.training.run_logger import read_scalars

EVAL_EVERY = 20_000
"""Env steps between two evaluations: a run within this of a mark counts as having reached it."""

LAST_EVALS = 5
"""Evaluations averaged in a run's "last 5 mean"."""

_SEED = re.compile(r"seed(\d+)")


def find_runs(root: str | Path) -> dict[str, dict[str, list[Path]]]:
    """Run folders under ``root``: task -> setting -> ``seed<N>`` folders, seeds ascending.

    A folder counts when its ``metrics.csv`` has at least one evaluation; tasks are in
    :func:`task_order`, settings alphabetical, and tasks or settings without a run are left out.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"results folder {root} does not exist")
    runs: dict[str, dict[str, list[Path]]] = {}
    task_dirs = {d.name: d for d in root.iterdir() if d.is_dir()}
    for task_dir in (task_dirs[name] for name in task_order(task_dirs)):
        settings = {s.name: _seed_dirs(s) for s in sorted(task_dir.iterdir()) if s.is_dir()}
        settings = {name: seeds for name, seeds in settings.items() if seeds}
        if settings:
            runs[task_dir.name] = settings
    return runs


def task_order(tasks: Iterable[str]) -> list[str]:
    """``tasks`` (names) in the order of panels and table rows: the Figure 5 tasks in registry order
    (:func:`~reskill_rl.envs.registration.figure5_task_names`), then the others alphabetically."""
    rank = {task: i for i, task in enumerate(figure5_task_names())}
    return sorted(tasks, key=lambda task: (rank.get(task, len(rank)), task))


def _seed_dirs(setting_dir: Path) -> list[Path]:
    """The ``seed<N>`` folders of a setting that hold evaluations, by ascending N."""
    seeds = [d for d in setting_dir.iterdir() if d.is_dir() and _SEED.fullmatch(d.name) and _has_evaluations(d)]
    return sorted(seeds, key=_seed)


def _seed(run_dir: Path) -> int:
    return int(_SEED.fullmatch(run_dir.name).group(1))


def _has_evaluations(run_dir: Path) -> bool:
    try:
        read_metrics(run_dir)
    except (FileNotFoundError, ValueError):  # no metrics.csv, or no evaluation in it yet
        return False
    return True


def run_table(root: str | Path, target: float = 0.9, marks: Sequence[int] = (1_000_000, 2_000_000)) -> list[dict]:
    """One row per run of :func:`find_runs`, in its order.

    Keys: ``task``, ``setting``, ``seed``; ``env_steps``, the env steps of the last evaluation;
    ``target`` and ``first_at_target``, the first evaluated env step whose success rate is
    ``>= target`` (``None`` if none); ``success_at``, mark (env steps) -> success rate of the
    last evaluation at or before the mark, ``None`` where the run stopped more than
    :data:`EVAL_EVERY` steps short of it; ``last_mean``, the mean success rate of the last
    :data:`LAST_EVALS` evaluations; ``best``, the highest success rate; ``first_rewarded``, the
    env step of the first batch with a rewarded training episode (``None`` if none was, or the
    run kept no training log).
    """
    return [
        {"task": task, "setting": setting, "seed": _seed(run_dir), **_run_row(run_dir, target, marks)}
        for task, settings in find_runs(root).items()
        for setting, run_dirs in settings.items()
        for run_dir in run_dirs
    ]


def _run_row(run_dir: Path, target: float, marks: Sequence[int]) -> dict:
    metrics = read_metrics(run_dir)
    steps, success = metrics["env_steps"], metrics["success_rate"]
    hits = np.flatnonzero(success >= target - 1e-6)  # rates are stored from float32: 0.9 reads 0.89999998
    return {
        "env_steps": int(steps[-1]),
        "target": target,
        "first_at_target": int(steps[hits[0]]) if hits.size else None,
        "success_at": {mark: _success_at(steps, success, mark) for mark in marks},
        "last_mean": float(success[-LAST_EVALS:].mean()),
        "best": float(success.max()),
        "first_rewarded": first_rewarded_episode(run_dir),
    }


def first_rewarded_episode(run_dir: Path) -> int | None:
    """Env steps at the first collection batch whose finished training episodes had a positive
    mean return, from the logged ``train/episode_return``
    (:func:`~reskill_rl.training.run_logger.read_scalars`; in a stored run, whose scalars are
    window means, the last batch of the first such window); ``None`` if there was none or the run
    logged no such scalar."""
    logged = read_scalars(run_dir, ["train/episode_return"]).get("train/episode_return")
    if logged is None:
        return None
    steps, returns = logged
    rewarded = np.flatnonzero(returns > 0)
    return int(steps[rewarded[0]]) if rewarded.size else None


def _success_at(steps: np.ndarray, success: np.ndarray, mark: int) -> float | None:
    """Success of the last evaluation at env step ``<= mark``; ``None`` if the run fell short of it."""
    if steps[-1] < mark - EVAL_EVERY:
        return None
    return float(success[np.searchsorted(steps, mark, side="right") - 1])


def format_table(rows: Sequence[dict]) -> str:
    """Rows of :func:`run_table` as a GitHub markdown table (steps as ``420k``, ``1.2M``; missing ``-``)."""
    if not rows:
        return "(no runs)"
    marks = list(rows[0]["success_at"])
    header = ["task", "setting", "seed", "env steps", f"first >= {rows[0]['target']:g}"]
    header += [f"success at {format_steps(mark)}" for mark in marks] + [
        "last 5 mean",
        "best",
        "first rewarded train episode",
    ]
    lines = [_markdown_row(header), _markdown_row(["---"] * len(header))]
    for row in rows:
        cells = [row["task"], row["setting"], str(row["seed"]), format_steps(row["env_steps"])]
        cells.append("-" if row["first_at_target"] is None else format_steps(row["first_at_target"]))
        cells += [_rate(row["success_at"][mark]) for mark in marks] + [_rate(row["last_mean"]), _rate(row["best"])]
        cells.append("none" if row["first_rewarded"] is None else format_steps(row["first_rewarded"]))
        lines.append(_markdown_row(cells))
    return "\n".join(lines)


def format_steps(steps: float) -> str:
    """Env steps, short: ``840``, ``420k``, ``1.2M``, ``1.98M``, ``2M``."""
    if steps >= 1_000_000:
        return f"{steps / 1_000_000:.2f}".rstrip("0").rstrip(".") + "M"
    if steps >= 1_000:
        return f"{steps / 1_000:.0f}k"
    return f"{steps:.0f}"


def _rate(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def _markdown_row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def plot_results(
    root: str | Path, out_png: str | Path, scripted: Mapping[str, Mapping[str, float]] | None = None
) -> Path:
    """One panel per task of :func:`find_runs`, side by side; returns the PNG's path.

    Per setting: the mean success rate over its seeds against env steps and the band from the
    lowest to the highest seed, on the env steps all its seeds reached. Reference lines: the
    untrained policy (mean first evaluation over all runs of the task, dashed grey) and, where
    ``scripted`` (task -> controller -> success rate) has the task, its best controller (dotted black).
    """
    runs = find_runs(root)
    if not runs:
        raise ValueError(f"no run folder with evaluations under {root}")
    return plot_panels(runs, out_png, scripted)


def plot_panels(
    runs: Mapping[str, Mapping[str, Sequence[Path]]],
    out_png: str | Path,
    scripted: Mapping[str, Mapping[str, float]] | None = None,
    max_env_steps: int | None = None,
    metric: str = SUCCESS,
) -> Path:
    """The figure of :func:`plot_results` for ``runs`` (task -> setting -> run folders, one per
    seed, as :func:`find_runs` gives them), each curve the ``metric``'s
    (:func:`~reskill_rl.analysis.learning_curves.success_over_seeds`) cut at ``max_env_steps``
    when given; returns the PNG's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import cycler
    from matplotlib.ticker import FuncFormatter

    # Ten colours, then the same ten dashed, then dotted: a panel of many settings (Pyramid
    # Stack's options) still gives each setting its own line.
    styles = cycler(linestyle=["-", "--", ":"]) * cycler(color=plt.get_cmap("tab10").colors)
    fig, axes = plt.subplots(1, len(runs), figsize=(5 * len(runs), 4), squeeze=False)
    legends = []
    for ax, (task, settings) in zip(axes[0], runs.items(), strict=True):
        ax.set_prop_cycle(styles)
        for setting, run_dirs in settings.items():
            _plot_setting(ax, setting, run_dirs, max_env_steps, metric)
        _plot_references(ax, settings, (scripted or {}).get(task), metric)
        ax.set_title(task.replace("_", " "))
        ax.set_xlabel("env steps")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: format_steps(x)))
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        # Below the panel, not over the curves: a task with a dozen settings has a legend as tall as its axes.
        legend = ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize="small", frameon=False)
        legend.set_in_layout(False)  # tight_layout keeps the axes' size; savefig's bbox takes the legends in
        legends.append(legend)
    axes[0][0].set_ylabel(SUCCESS_LABELS[metric])
    fig.tight_layout()
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120, bbox_inches="tight", bbox_extra_artists=legends)
    plt.close(fig)
    return out


def _plot_setting(ax, setting: str, run_dirs: Sequence[Path], max_env_steps: int | None, metric: str) -> None:
    """Mean success over seeds and the min-max band, truncated to the setting's shortest run (and
    to ``max_env_steps``)."""
    steps, success, _ = success_over_seeds(run_dirs, max_env_steps, metric)
    label = f"{setting} ({len(run_dirs)} seed{'s' if len(run_dirs) > 1 else ''})"
    (line,) = ax.plot(steps, success.mean(0), label=label)
    if len(run_dirs) > 1:
        ax.fill_between(steps, success.min(0), success.max(0), color=line.get_color(), alpha=0.2)


def _plot_references(
    ax, settings: Mapping[str, Sequence[Path]], scripted: Mapping[str, float] | None, metric: str = SUCCESS
) -> None:
    """The untrained policy's success at its first (deterministic) evaluation (dashed grey; so
    labelled on a figure of another ``metric``) and the best scripted controller's (dotted black)."""
    untrained = np.mean([read_metrics(d)["success_rate"][0] for dirs in settings.values() for d in dirs])
    label = "untrained policy" if metric == SUCCESS else "untrained policy (deterministic evaluation)"
    ax.axhline(untrained, color="grey", ls="--", lw=1, label=label)
    if scripted:
        label, success = max(scripted.items(), key=lambda item: item[1])
        ax.axhline(success, color="black", ls=":", lw=1.2, label=f"scripted {label}")


def measure_scripted(tasks: Iterable[str], episodes: int = 20, seed: int = 0) -> dict[str, dict[str, float]]:
    """Task -> scripted controller -> its success rate on the task (``episodes`` seeded
    episodes from ``seed``, no action noise). The controllers of a task are those that
    :data:`~reskill_rl.analysis.controller_report.REPORT_PAIRS` meant for it: push and
    pick_place on the block tasks, hook on complex_hook. Runs the simulator."""
    from reskill_rl.analysis.controller_report import REPORT_PAIRS, success_rate

    tasks = list(tasks)
    unknown = [task for task in tasks if task not in task_names()]
    if unknown:
        raise ValueError(f"unknown tasks {unknown}; tasks: {', '.join(task_names())}")
    return {
        task: {
            controller: success_rate(controller, task_named(task).env_id, episodes, seed, None)
            for controller, envs in REPORT_PAIRS.items()
            if task_named(task).env_id in envs[1:]
        }
        for task in tasks
    }
