"""Statistics over seeds that hold on few runs, from rliable (Agarwal et al., NeurIPS 2021).

Per task and method, the scores are the runs' final success rates (``summary.json``'s
``final_eval``: 100 deterministic episodes seeded apart from training and the periodic
evaluations). For each method: the interquartile mean (IQM) with its 95% stratified bootstrap
interval, the mean, and the probability that the reference method (ReSkill) beats it,
``P(X > Y)`` over pairs of runs (ties count half), with its interval; and rliable's performance
profile (share of runs above each success rate). rliable is the ``analysis`` extra
(``pip install -e ".[analysis]"``, part of ``dev``); on 3 seeds the IQM is the mean (a quarter of 3
rounds down to nothing to trim), on 5 it drops the best and the worst.
"""

from __future__ import annotations

import contextlib
import json
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

REFERENCE = "reskill"
"""The method whose probability of improvement over each other method is reported."""
REPS = 2_000
"""Bootstrap resamples (rliable's default is 50,000): arch resamples in a Python loop, about 3 ms
each here, and with 3-5 runs per cell the interval's ends settle long before 2,000."""


def _rliable():
    try:
        from rliable import library, metrics
    except ImportError as error:
        raise ImportError('the statistics need rliable: pip install -e ".[analysis]" (part of ".[dev]")') from error
    return library, metrics


@contextlib.contextmanager
def _numpy_seeded(seed: int):
    """numpy's global stream seeded with ``seed`` for the block, restored after: rliable's
    bootstraps (through arch) draw from it as well as from the ``random_state`` they are given,
    which arch 7 warns it will stop taking (that one warning is silenced here)."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():  # arch deprecates the RandomState that rliable hands it; it still works
            warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
            yield
    finally:
        np.random.set_state(state)


def final_eval(run_dir: Path) -> dict | None:
    """A run's final evaluation (``summary.json``'s ``final_eval``: ``success_rate``, ``env_steps``,
    ...), ``None`` without one."""
    path = Path(run_dir) / "summary.json"
    return json.loads(path.read_text()).get("final_eval") if path.is_file() else None


def final_success(run_dir: Path) -> float | None:
    """A run's final success rate (:func:`final_eval`), ``None`` without one."""
    final = final_eval(run_dir)
    return None if final is None else float(final["success_rate"])


def task_statistics(
    scores: Mapping[str, Sequence[float]], reference: str = REFERENCE, reps: int = REPS, seed: int = 0
) -> list[dict]:
    """One row per method of ``scores`` (method -> final success of each of its runs, on one task):
    ``method``, ``runs``, ``iqm`` and ``iqm_ci`` (95% stratified bootstrap), ``mean``, and, when
    ``reference`` is among the methods, ``p_improvement`` (``P(reference > method)``) and its
    ``p_improvement_ci`` (``None`` for the reference itself). ``seed`` fixes the bootstrap."""
    library, metrics = _rliable()
    arrays = {method: np.asarray(values, dtype=np.float64).reshape(-1, 1) for method, values in scores.items()}
    empty = sorted(method for method, values in arrays.items() if values.size == 0)
    if empty:
        raise ValueError(f"no final scores for {empty}")

    def aggregates(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    with _numpy_seeded(seed):
        point, interval = library.get_interval_estimates(
            arrays, aggregates, reps=reps, random_state=np.random.RandomState(seed)
        )
        improvement, improvement_ci = {}, {}
        pairs = {m: [arrays[reference], v] for m, v in arrays.items() if m != reference} if reference in arrays else {}
        if pairs:
            improvement, improvement_ci = library.get_interval_estimates(
                pairs, metrics.probability_of_improvement, reps=reps, random_state=np.random.RandomState(seed)
            )
    rows = []
    for method, values in arrays.items():
        rows.append(
            {
                "method": method,
                "runs": int(values.shape[0]),
                "iqm": float(point[method][0]),
                "iqm_ci": (float(interval[method][0, 0]), float(interval[method][1, 0])),
                "mean": float(point[method][1]),
                "p_improvement": float(improvement[method]) if method in improvement else None,
                "p_improvement_ci": tuple(float(v) for v in np.ravel(improvement_ci[method]))
                if method in improvement_ci
                else None,
            }
        )
    return rows


def final_statistics(runs: Mapping[str, Mapping[str, Sequence[Path]]], reference: str = REFERENCE, reps: int = REPS):
    """:func:`task_statistics` of every task of ``runs`` (task -> method -> run folders) on the runs'
    final evaluations: ``(rows by task, scores by task, methods left out)``, a method being left
    out of a task (``"task/method"``) when one of its runs has no ``final_eval``."""
    rows, scores, left_out = {}, {}, []
    for task, methods in runs.items():
        finals = {method: [final_success(run) for run in run_dirs] for method, run_dirs in methods.items()}
        left_out += [f"{task}/{method}" for method, values in finals.items() if None in values]
        scores[task] = {method: values for method, values in finals.items() if None not in values}
        if scores[task]:
            rows[task] = task_statistics(scores[task], reference, reps)
            for row in rows[task]:  # the budget each method's runs were evaluated at
                row["env_steps"] = sorted(
                    {int(final_eval(run).get("env_steps") or 0) for run in methods[row["method"]]}
                )
    return rows, {task: s for task, s in scores.items() if s}, left_out


def format_statistics(rows_by_task: Mapping[str, list[dict]], reference: str = REFERENCE) -> str:
    """Rows of :func:`task_statistics` per task as a markdown table."""
    from reskill_rl.analysis.results import format_steps

    header = ["task", "method", "runs", "IQM final success (95% CI)", "mean", f"P({reference} > method) (95% CI)"]
    header.append("evaluated at (env steps)")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for task, rows in rows_by_task.items():
        for row in rows:
            low, high = row["iqm_ci"]
            if row["p_improvement"] is None:
                improvement = "-"
            else:
                p_low, p_high = row["p_improvement_ci"]
                improvement = f"{row['p_improvement']:.2f} ({p_low:.2f}-{p_high:.2f})"
            cells = [
                task,
                row["method"],
                str(row["runs"]),
                f"{row['iqm']:.2f} ({low:.2f}-{high:.2f})",
                f"{row['mean']:.2f}",
                improvement,
                ", ".join(format_steps(steps) for steps in row.get("env_steps", [])) or "-",
            ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_performance_profiles(
    scores_by_task: Mapping[str, Mapping[str, Sequence[float]]], out_png: str | Path, reps: int = REPS, seed: int = 0
) -> Path:
    """rliable's performance profile per task (share of a method's runs whose final success
    exceeds each ``tau`` in [0, 1], with 95% bootstrap bands), one panel per task, to ``out_png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    library, _ = _rliable()
    taus = np.linspace(0.0, 1.0, 51)
    fig, axes = plt.subplots(1, len(scores_by_task), figsize=(5 * len(scores_by_task), 4), squeeze=False)
    for ax, (task, scores) in zip(axes[0], scores_by_task.items(), strict=True):
        arrays = {method: np.asarray(v, dtype=np.float64).reshape(-1, 1) for method, v in scores.items()}
        with _numpy_seeded(seed):
            profiles, bands = library.create_performance_profile(arrays, taus, reps=reps)
        plot_utils.plot_performance_profiles(
            profiles,
            taus,
            performance_profile_cis=bands,
            ax=ax,
            xlabel="final success rate (tau)",
            ylabel="share of runs above tau",
        )
        ax.set_title(task)
        ax.legend(ax.get_lines()[: len(arrays)], list(arrays), fontsize=7, loc="lower left")
    fig.tight_layout()
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
