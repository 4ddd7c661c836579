"""The results table and figure over a handmade results folder (no training, no simulator)."""

import time
from pathlib import Path

import pytest

from reskill_rl.analysis.results import find_runs, format_steps, format_table, measure_scripted, plot_results, run_table

EVERY = 20_000


def write_run(run_dir: Path, last_step: int, success) -> None:
    """``metrics.csv`` with an evaluation every 20k env steps up to ``last_step``; ``success(step)``."""
    run_dir.mkdir(parents=True)
    lines = ["env_steps,success_rate,episode_return,residual_weight,wall_time_s"]
    lines += [f"{s},{success(s)},0.0,0.5,{s / 1000}" for s in range(0, last_step + 1, EVERY)]
    (run_dir / "metrics.csv").write_text("\n".join(lines) + "\n")


@pytest.fixture
def root(tmp_path: Path) -> Path:
    """slippery_push: block (seeds 0 and 2 to 2M, seed 10 to 1M only) and block_ref (seed 0 to
    1.98M; seed 1 without metrics, seed 3 with a header only); complex_hook: hook (seeds 0, 1 to 400k)."""
    push = tmp_path / "slippery_push"
    write_run(push / "block" / "seed0", 2_000_000, lambda s: s / 2_000_000)  # 0.90 at 1.8M
    write_run(push / "block" / "seed2", 2_000_000, lambda s: 0.0)
    write_run(push / "block" / "seed10", 1_000_000, lambda s: 0.5)
    write_run(push / "block_ref" / "seed0", 1_980_000, lambda s: 0.2)
    (push / "block_ref" / "seed1").mkdir()
    (push / "block_ref" / "seed1" / "config.json").write_text("{}")
    (push / "block_ref" / "seed3").mkdir()
    (push / "block_ref" / "seed3" / "metrics.csv").write_text("env_steps,success_rate\n")
    hook = tmp_path / "complex_hook" / "hook"
    write_run(hook / "seed0", 400_000, lambda s: 1.0 if s >= 300_000 else 0.0)
    write_run(hook / "seed1", 400_000, lambda s: 0.8999999761581421 if s == 200_000 else 0.0)  # float32's 0.9
    train_log = hook / "seed0" / "logs" / "reskill_complex_hook" / "scalars" / "train"
    train_log.mkdir(parents=True)
    (train_log / "episode_return.csv").write_text("4000,0.0\n8000,0.0125\n12000,0.0\n")
    return tmp_path


def test_find_runs_orders_tasks_and_seeds_and_skips_folders_without_evaluations(root: Path):
    runs = find_runs(root)
    assert list(runs) == ["slippery_push", "complex_hook"]
    assert {setting: [d.name for d in dirs] for setting, dirs in runs["slippery_push"].items()} == {
        "block": ["seed0", "seed2", "seed10"],
        "block_ref": ["seed0"],
    }
    assert [d.name for d in runs["complex_hook"]["hook"]] == ["seed0", "seed1"]


def test_run_table(root: Path):
    rows = {(r["task"], r["setting"], r["seed"]): r for r in run_table(root)}
    assert len(rows) == 6
    ramp, short, near_2m = (
        rows["slippery_push", "block", 0],
        rows["slippery_push", "block", 10],
        rows["slippery_push", "block_ref", 0],
    )
    assert ramp["first_at_target"] == 1_800_000
    assert rows["slippery_push", "block", 2]["first_at_target"] is None
    assert rows["complex_hook", "hook", 0]["first_at_target"] == 300_000
    assert rows["complex_hook", "hook", 1]["first_at_target"] == 200_000
    assert ramp["success_at"] == {1_000_000: 0.5, 2_000_000: 1.0}
    assert short["env_steps"] == 1_000_000 and short["success_at"] == {1_000_000: 0.5, 2_000_000: None}
    assert near_2m["success_at"][2_000_000] == 0.2  # 1.98M is within one evaluation of 2M
    assert rows["complex_hook", "hook", 0]["success_at"] == {1_000_000: None, 2_000_000: None}
    assert ramp["last_mean"] == pytest.approx(0.98) and ramp["best"] == 1.0
    assert rows["complex_hook", "hook", 0]["first_rewarded"] == 8000 and ramp["first_rewarded"] is None


def test_format_table(root: Path):
    table = format_table(run_table(root))
    lines = table.splitlines()
    assert lines[0] == (
        "| task | setting | seed | env steps | first >= 0.9 | success at 1M | success at 2M | last 5 mean | best "
        "| first rewarded train episode |"
    )
    assert "| slippery_push | block | 0 | 2M | 1.8M | 0.50 | 1.00 | 0.98 | 1.00 | none |" in lines
    assert "| slippery_push | block | 10 | 1M | - | 0.50 | - | 0.50 | 0.50 | none |" in lines
    assert "| slippery_push | block_ref | 0 | 1.98M | - | 0.20 | 0.20 | 0.20 | 0.20 | none |" in lines
    assert "| complex_hook | hook | 0 | 400k | 300k | - | - | 1.00 | 1.00 | 8k |" in lines
    assert len(lines) == 2 + 6


def test_format_steps():
    assert [format_steps(s) for s in (0, 840, 420_000, 1_200_000, 2_000_000)] == ["0", "840", "420k", "1.2M", "2M"]


def test_plot_results(root: Path, tmp_path: Path, saved_figure: dict):
    scripted = {"slippery_push": {"push": 0.3, "pick_place": 0.6}}
    png = plot_results(root, tmp_path / "out" / "results.png", scripted)
    assert png.is_file() and png.stat().st_size > 1000
    assert saved_figure["titles"] == ["slippery push", "complex hook"]
    push, hook = saved_figure["lines"]
    assert set(push) == {"block (3 seeds)", "block_ref (1 seed)", "untrained policy", "scripted pick_place"}
    assert set(hook) == {"hook (2 seeds)", "untrained policy"}
    assert push["block (3 seeds)"].get_xdata()[-1] == 1_000_000  # truncated to the shortest seed
    assert push["untrained policy"].get_ydata()[0] == pytest.approx(0.175)  # first rows: (0 + 0 + 0.5 + 0.2) / 4
    assert push["scripted pick_place"].get_ydata()[0] == 0.6


def test_missing_root_is_named(tmp_path: Path):
    missing = tmp_path / "nowhere"
    with pytest.raises(FileNotFoundError, match="nowhere"):
        find_runs(missing)


def test_measure_scripted_rejects_unknown_tasks():
    with pytest.raises(ValueError, match="unknown tasks"):
        measure_scripted(["no_such_task"], episodes=1)


def test_a_learning_curve_setting_names_skills_or_an_algorithm(tmp_path):
    """``benchmarks/learning_curves.py`` files ReSkill runs under their skills and baselines under
    their algorithm; only the recipes with collector workers get ``--workers 1``."""
    import importlib.util

    path = Path(__file__).parents[1] / "benchmarks" / "learning_curves.py"
    spec = importlib.util.spec_from_file_location("learning_curves", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.setting_arguments("block_ref")[:4] == ["--skills", "block_ref", "--workers", "1"]
    assert script.setting_arguments("reskill_no_residual") == ["--algo", "reskill_no_residual", "--workers", "1"]
    assert script.setting_arguments("spirl") == ["--algo", "spirl"]
    overlay = script.setting_arguments("block+hl_entropy")
    assert overlay[-2] == "--config" and Path(overlay[-1]).name == "hl_entropy.yaml"
    with pytest.raises(SystemExit, match="no overlay"):
        script.setting_arguments("ppo+no_such_overlay")
    # past the sweep's deadline a run is not started (it waits for the next call of the command)
    assert script.run("slippery_push", "block", 0, 1000, tmp_path, deadline=time.monotonic() - 1) is None
    assert not list(tmp_path.iterdir())


def test_a_panel_of_many_settings_gives_each_its_own_line(tmp_path: Path, saved_figure: dict):
    """Past ten settings the colours repeat dashed, so no two lines of a panel look alike, and the
    legend sits below the panel rather than over its curves."""
    for i in range(12):
        write_run(tmp_path / "pyramid_stack" / f"block+option{i:02d}" / "seed0", 40_000, lambda s: 0.1)
    plot_results(tmp_path, tmp_path / "results.png")
    (lines,) = saved_figure["lines"]
    styles = {(line.get_color(), line.get_linestyle()) for label, line in lines.items() if "option" in label}
    assert len(styles) == 12
    ax = next(iter(lines.values())).axes
    assert ax.get_legend().get_window_extent().y1 < ax.get_window_extent().y0
