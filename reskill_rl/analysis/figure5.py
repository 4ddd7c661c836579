"""The paper's Figure 5 from a results store: one panel per Figure 5 task, every method's success over its seeds.

The store holds run folders ``<root>/<task>/<setting>/seed<N>/`` (:mod:`~reskill_rl.analysis.results_store`).
A method's setting on a task is the folder named after the method, except ReSkill's, which is the
headline setting of the task (:data:`~reskill_rl.analysis.results_store.HEADLINE`: ``block`` on the
block tasks, ``hook`` on Complex Hook). Only finished runs count (a ``summary.json``), each read up
to the env steps its summary records, so a run in progress, or one resumed to a larger budget, leaves
the figure as it was until it finishes. Success rates are shares of the evaluation episodes in [0, 1];
steps are env (inner) steps.
"""

from __future__ import annotations

import json
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from reskill_rl.analysis.learning_curves import SUCCESS, SUCCESS_LABELS, read_metrics
from reskill_rl.analysis.results import find_runs, format_steps
from reskill_rl.analysis.results_store import HEADLINE
from reskill_rl.analysis.statistics import REFERENCE
from reskill_rl.envs.registration import figure5_task_names

FIGURE5_ENV_STEPS = 1_000_000
"""Env steps the figure's curves are cut at: the budget of the comparison (SAC and HAC stopped at
300k), so ReSkill's runs that went on to 2M are compared where the others stopped."""

FULL_SEEDS = 3
"""Seeds of a complete cell of the figure; a panel notes the methods with fewer."""

Runs = dict[str, dict[str, list[Path]]]
"""Task -> method -> run folders, by ascending seed."""


def headline_settings() -> dict[str, str]:
    """Task -> the setting of its ReSkill runs, from :data:`~reskill_rl.analysis.results_store.HEADLINE`."""
    return {name.split("/")[0]: name.split("/")[1] for name in HEADLINE}


def figure5_setting(task: str, method: str) -> str:
    """The results folder (setting) of ``method``'s runs on ``task``: the headline one for ReSkill,
    else the method's own name (``reskill_no_residual``, ``sac``, ...)."""
    return headline_settings().get(task, method) if method == REFERENCE else method


def finished(run_dir: Path) -> bool:
    """Whether the run finished: its ``summary.json`` is written."""
    return (run_dir / "summary.json").is_file()


def finished_runs(root: str | Path, methods: Sequence[str]) -> Runs:
    """Every Figure 5 task (registry order, :func:`~reskill_rl.envs.registration.figure5_task_names`)
    -> each of ``methods`` (in their order) that has a finished run there -> its finished run
    folders; a task without any is an empty dict."""
    found = find_runs(root)
    runs: Runs = {}
    for task in figure5_task_names():
        settings = found.get(task, {})
        runs[task] = {}
        for method in methods:
            run_dirs = [d for d in settings.get(figure5_setting(task, method), []) if finished(d)]
            if run_dirs:
                runs[task][method] = run_dirs
    return runs


def finished_curves(run_dirs: Sequence[Path], max_env_steps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``steps [T]`` and ``success [runs, T]`` of finished runs: each run's evaluations up to its
    summary's ``env_steps`` (and ``max_env_steps``), on the evaluations all of them reached."""
    metrics = []
    for run_dir in run_dirs:
        end = json.loads((run_dir / "summary.json").read_text())["env_steps"]
        metrics.append(read_metrics(run_dir, end if max_env_steps is None else min(end, max_env_steps)))
    length = min(len(m["env_steps"]) for m in metrics)
    return metrics[0]["env_steps"][:length], np.stack([m[SUCCESS][:length] for m in metrics])


def plot_figure5(runs: Runs, out_png: str | Path, max_env_steps: int = FIGURE5_ENV_STEPS) -> Path:
    """The four panels side by side (``runs`` as :func:`finished_runs` gives them), each method's
    mean success over its seeds and the min-max band, cut at ``max_env_steps``; one legend for all
    panels, a method drawn in one colour everywhere. Returns the PNG's path.

    Each method is labelled with the env steps its curves reach (:func:`budgets`) when those differ
    between methods; a panel notes its methods with fewer than :data:`FULL_SEEDS` seeds or ending
    short of that budget, and the methods with no finished run on it.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    methods = list(dict.fromkeys(method for task_runs in runs.values() for method in task_runs))
    colours = dict(zip(methods, plt.get_cmap("tab10").colors, strict=False))
    curves = {
        task: {m: finished_curves(d, max_env_steps) for m, d in task_runs.items()} for task, task_runs in runs.items()
    }
    budget = budgets(curves)
    labels = method_labels(budget)
    fig, axes = plt.subplots(1, len(runs), figsize=(4.6 * len(runs), 4), squeeze=False, sharey=True)
    for ax, (task, task_curves) in zip(axes[0], curves.items(), strict=True):
        for method, (steps, success) in task_curves.items():
            ax.plot(steps, success.mean(0), color=colours[method], label=labels[method])
            ax.fill_between(steps, success.min(0), success.max(0), color=colours[method], alpha=0.18, lw=0)
        ax.set_title(task.replace("_", " ").title())
        note = panel_note(task_curves, budget, methods)
        if note:
            ax.text(0.02, 0.98, note, transform=ax.transAxes, va="top", fontsize=7, color="0.25")
        ax.set_xlim(0, max_env_steps)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("env steps")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: format_steps(x)))
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(SUCCESS_LABELS[SUCCESS])
    handles = [plt.Line2D([], [], color=colours[m], lw=2) for m in methods]
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.legend(handles, [labels[m] for m in methods], loc="lower center", ncol=min(len(methods), 8), frameon=False)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def budgets(curves: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]]) -> dict[str, int]:
    """Method -> the most env steps its curve reaches on any task (``curves``: task -> method ->
    ``(steps, success)``): the budget it was trained to, within the figure's cut."""
    reached: dict[str, int] = {}
    for task_curves in curves.values():
        for method, (steps, _) in task_curves.items():
            reached[method] = max(reached.get(method, 0), int(steps[-1]))
    return reached


def method_labels(budget: Mapping[str, int]) -> dict[str, str]:
    """Method -> its legend label: the name, with its budget (``sac (300k)``) when the methods'
    budgets differ."""
    if len(set(budget.values())) <= 1:
        return {method: method for method in budget}
    return {method: f"{method} ({format_steps(steps)})" for method, steps in budget.items()}


def panel_note(
    task_curves: Mapping[str, tuple[np.ndarray, np.ndarray]], budget: Mapping[str, int], methods: Sequence[str]
) -> str:
    """What a panel lacks, one line each, wrapped: its methods with fewer than :data:`FULL_SEEDS`
    seeds or whose curve ends short of the method's budget (``spirl: 2 seeds, to 600k``), and the
    ``methods`` with no finished run on the task; empty when nothing is missing."""
    lines = []
    for method, (steps, success) in task_curves.items():
        parts = [f"{len(success)} seed{'s' if len(success) > 1 else ''}"] if len(success) < FULL_SEEDS else []
        if steps[-1] < budget[method]:
            parts.append(f"to {format_steps(steps[-1])}")
        if parts:
            lines.append(f"{method}: {', '.join(parts)}")
    missing = [method for method in methods if method not in task_curves]
    if missing:
        lines.append("no finished run yet: " + ", ".join(missing))
    return "\n".join(textwrap.fill(line, 48, subsequent_indent="  ") for line in lines)
