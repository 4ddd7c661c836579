"""Figure 5 in four panels over a handmade results store (no training, no simulator)."""

import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from reskill_rl.analysis.figure5 import (
    figure5_setting,
    finished_curves,
    finished_runs,
    method_labels,
    panel_note,
    plot_figure5,
)
from reskill_rl.envs.registration import figure5_task_names

EVERY = 20_000
METHODS = ["reskill", "reskill_no_residual", "sac"]


def write_run(run_dir: Path, success: list[float], summary_steps: int | None) -> None:
    """A stored run: ``metrics.csv`` with ``success[i]`` at ``i * EVERY`` env steps, a config, and
    a ``summary.json`` at ``summary_steps`` (none: a run in progress)."""
    run_dir.mkdir(parents=True)
    lines = ["env_steps,success_rate,episode_return,wall_time_s"]
    lines += [f"{i * EVERY},{rate},0.0,{i}" for i, rate in enumerate(success)]
    (run_dir / "metrics.csv").write_text("\n".join(lines) + "\n")
    task = run_dir.parts[-3]
    (run_dir / "config.json").write_text(json.dumps({"task": task, "skills": None, "seed": int(run_dir.name[4:])}))
    if summary_steps is not None:
        (run_dir / "summary.json").write_text(json.dumps({"env_steps": summary_steps}))


@pytest.fixture
def root(tmp_path: Path) -> Path:
    """slippery_push: ReSkill (``block``) seeds 0-2 to 100k, SAC seeds 0-2 to 60k, the no-residual
    ablation seed 0 finished at 60k and seed 1 in progress; pyramid_stack: ReSkill seed 0 only,
    resumed past its summary's 40k; complex_hook: ReSkill (``hook``) seeds 0 and 1; an extra
    ReSkill setting (``block+other``) that is not Figure 5's."""
    push = tmp_path / "slippery_push"
    for seed in range(3):
        write_run(push / "block" / f"seed{seed}", [0.0, 0.2 * seed, 0.4, 0.6, 0.8, 0.9], 100_000)
        write_run(push / "sac" / f"seed{seed}", [0.0, 0.1, 0.1, 0.05 * seed], 60_000)
    write_run(push / "block+other" / "seed0", [1.0] * 6, 100_000)
    write_run(push / "reskill_no_residual" / "seed0", [0.0, 0.1, 0.2, 0.3], 60_000)
    write_run(push / "reskill_no_residual" / "seed1", [0.0, 0.5], None)
    write_run(tmp_path / "pyramid_stack" / "block" / "seed0", [0.0, 0.0, 0.1, 0.9, 0.9], 40_000)
    for seed in range(2):
        write_run(tmp_path / "complex_hook" / "hook" / f"seed{seed}", [0.1, 0.3 + 0.1 * seed, 0.5], 40_000)
    return tmp_path


def test_reskill_is_the_headline_setting_and_the_others_their_own_folder():
    assert [figure5_setting(task, "reskill") for task in figure5_task_names()] == ["block", "block", "block", "hook"]
    assert figure5_setting("complex_hook", "sac") == "sac"


def test_finished_runs_keeps_figure5_settings_and_finished_seeds_in_order(root: Path):
    runs = finished_runs(root, METHODS)
    assert list(runs) == ["slippery_push", "table_cleanup", "pyramid_stack", "complex_hook"]
    names = {task: {m: [d.name for d in dirs] for m, dirs in task_runs.items()} for task, task_runs in runs.items()}
    assert names == {
        "slippery_push": {
            "reskill": ["seed0", "seed1", "seed2"],
            "reskill_no_residual": ["seed0"],  # seed1 has no summary.json yet
            "sac": ["seed0", "seed1", "seed2"],
        },
        "table_cleanup": {},
        "pyramid_stack": {"reskill": ["seed0"]},
        "complex_hook": {"reskill": ["seed0", "seed1"]},
    }
    assert runs["slippery_push"]["reskill"][0].parent.name == "block"


def test_a_curve_ends_at_its_summary_and_at_the_cut(root: Path):
    steps, success = finished_curves(finished_runs(root, METHODS)["pyramid_stack"]["reskill"])
    assert steps.tolist() == [0, 20_000, 40_000] and success.tolist() == [[0.0, 0.0, 0.1]]  # not the resumed 0.9s
    steps, success = finished_curves(finished_runs(root, METHODS)["slippery_push"]["reskill"], max_env_steps=40_000)
    assert steps.tolist() == [0, 20_000, 40_000]
    np.testing.assert_allclose(success[:, 1], [0.0, 0.2, 0.4])


def test_labels_carry_budgets_only_where_they_differ():
    assert method_labels({"reskill": 1_000_000, "sac": 300_000}) == {"reskill": "reskill (1M)", "sac": "sac (300k)"}
    assert method_labels({"reskill": 1_000_000, "ppo": 1_000_000}) == {"reskill": "reskill", "ppo": "ppo"}


def test_a_panel_notes_few_seeds_short_curves_and_missing_methods():
    curves = {
        "reskill": (np.array([0, 20_000, 40_000]), np.zeros((1, 3))),
        "sac": (np.array([0, 20_000]), np.zeros((3, 2))),
    }
    note = panel_note(curves, {"reskill": 40_000, "sac": 60_000}, ["reskill", "sac", "ppo"])
    assert note.splitlines() == ["reskill: 1 seed", "sac: to 20k", "no finished run yet: ppo"]
    full = {"reskill": (np.array([0, 20_000]), np.zeros((3, 2)))}
    assert panel_note(full, {"reskill": 20_000}, ["reskill"]) == ""


def test_the_figure_has_four_panels_in_registry_order_and_one_legend(root: Path, tmp_path: Path, monkeypatch):
    drawn = []
    savefig = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda fig, *a, **k: (drawn.append(fig), savefig(fig, *a, **k))[1])
    out = plot_figure5(finished_runs(root, METHODS), tmp_path / "out" / "figure5.png", max_env_steps=80_000)
    assert out.is_file() and out.stat().st_size > 10_000
    (fig,) = drawn
    assert [ax.get_title() for ax in fig.axes] == ["Slippery Push", "Table Cleanup", "Pyramid Stack", "Complex Hook"]
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == ["reskill (80k)", "reskill_no_residual (60k)", "sac (60k)"]
    assert all(ax.get_legend() is None for ax in fig.axes)
    push, cleanup, stack, hook = fig.axes
    assert [line.get_xdata()[-1] for line in push.get_lines()] == [80_000, 60_000, 60_000]  # cut at 80k
    np.testing.assert_allclose(push.get_lines()[0].get_ydata()[:2], [0.0, 0.2])  # mean of 0.0, 0.2, 0.4
    notes = {ax.get_title(): "\n".join(t.get_text() for t in ax.texts) for ax in fig.axes}
    assert notes["Slippery Push"] == "reskill_no_residual: 1 seed"
    assert notes["Table Cleanup"].startswith("no finished run yet: reskill,")
    assert notes["Pyramid Stack"].splitlines()[0] == "reskill: 1 seed, to 40k"
    assert notes["Complex Hook"].splitlines()[0] == "reskill: 2 seeds, to 40k"
    assert not cleanup.get_lines() and len(stack.get_lines()) == 1 and len(hook.get_lines()) == 1
