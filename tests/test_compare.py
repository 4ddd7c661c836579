"""``reskill compare`` over handmade run folders (no training, no simulator)."""

import json
from pathlib import Path

import pytest

from reskill_rl.analysis.compare import collect_runs, compare
from reskill_rl.cli import main
from reskill_rl.cli.recipes import config_for, config_from_run

EVERY = 20_000


def write_run(run_dir: Path, algo: str, task: str, seed: int, success, last_step: int = 100_000, **settings) -> None:
    """A run folder: the ``config.json`` of ``algo`` on ``task`` and a ``metrics.csv`` evaluated every
    20k env steps, ``success(step)``."""
    run_dir.mkdir(parents=True)
    config = config_for(algo, task, seed=seed, **settings).to_dict()
    (run_dir / "config.json").write_text(json.dumps(config))
    lines = ["env_steps,success_rate,episode_return,wall_time_s"]
    lines += [f"{s},{success(s)},0.0,{s / 1000}" for s in range(0, last_step + 1, EVERY)]
    (run_dir / "metrics.csv").write_text("\n".join(lines) + "\n")


@pytest.fixture
def root(tmp_path: Path) -> Path:
    """table_cleanup: reskill seeds 0, 1 (ramps to 1.0 and 0.5 at 100k); ppo seeds 0, 1 (0, then 0.1 at
    the end; seed 1 stops at 60k); slippery_push: reskill_no_prior seed 0 (0.9 from 40k)."""
    write_run(tmp_path / "tc" / "reskill" / "seed0", "reskill", "table_cleanup", 0, lambda s: s / 100_000)
    write_run(tmp_path / "tc" / "reskill" / "seed1", "reskill", "table_cleanup", 1, lambda s: s / 200_000)
    write_run(tmp_path / "tc" / "ppo" / "seed0", "ppo", "table_cleanup", 0, lambda s: 0.1 if s == 100_000 else 0.0)
    write_run(tmp_path / "tc" / "ppo" / "seed1", "ppo", "table_cleanup", 1, lambda s: 0.0, last_step=60_000)
    write_run(
        tmp_path / "sp" / "seed0",
        "reskill_no_prior",
        "slippery_push",
        0,
        lambda s: 0.8999999761581421 if s >= 40_000 else 0.0,
    )
    return tmp_path


def test_compare_draws_a_panel_per_task_and_writes_the_table(root, tmp_path, saved_figure, capsys):
    png = tmp_path / "out" / "figure5.png"
    # a task folder and a single run folder
    assert main(["compare", str(root / "tc"), str(root / "sp" / "seed0"), "--out", str(png)]) == 0
    assert png.is_file() and png.stat().st_size > 1000
    assert saved_figure["titles"] == ["slippery push", "table cleanup"]  # the results figure's task order
    push, cleanup = saved_figure["lines"]
    assert set(cleanup) == {"ppo (2 seeds)", "reskill (2 seeds)", "untrained policy"}
    assert cleanup["ppo (2 seeds)"].get_xdata()[-1] == 60_000  # the steps both seeds reached
    assert list(cleanup["reskill (2 seeds)"].get_ydata()) == pytest.approx([0.0, 0.15, 0.3, 0.45, 0.6, 0.75])
    assert set(push) == {"reskill_no_prior (1 seed)", "untrained policy"}
    table = (png.with_suffix(".md")).read_text()
    assert table.strip() in capsys.readouterr().out
    lines = table.splitlines()
    assert lines[0] == (
        "| task | method | seeds | env steps | final success (min-max) | best success "
        "| first step at 0.5 | first step at 0.9 |"
    )
    assert "| slippery_push | reskill_no_prior | 1 | 100k | 0.90 (0.90-0.90) | 0.90 | 40k | 40k |" in lines
    assert "| table_cleanup | ppo | 2 | 60k | 0.00 (0.00-0.00) | 0.05 | - | - |" in lines
    assert "| table_cleanup | reskill | 2 | 100k | 0.75 (0.50-1.00) | 0.75 | 80k | - |" in lines
    curves = lines[: lines.index("")]  # the curves' table, then the final evaluations' section
    assert len(curves) == 2 + 3
    assert lines[-1].startswith("without a final evaluation (`reskill evaluate RUN --final`): ")  # none here


def test_compare_cuts_every_run_at_the_budget_asked(root, tmp_path, saved_figure):
    # reskill seed 0 would reach 1.00 at 100k and ppo seed 0 its 0.1; cut at 60k neither is seen
    png = tmp_path / "cut.png"
    assert main(["compare", str(root / "tc"), "--out", str(png), "--env-steps", "60000"]) == 0
    (cleanup,) = saved_figure["lines"]
    assert cleanup["reskill (2 seeds)"].get_xdata()[-1] == 60_000
    lines = png.with_suffix(".md").read_text().splitlines()
    assert "| table_cleanup | reskill | 2 | 60k | 0.45 (0.30-0.60) | 0.45 | - | - |" in lines
    assert "| table_cleanup | ppo | 2 | 60k | 0.00 (0.00-0.00) | 0.00 | - | - |" in lines
    with pytest.raises(ValueError, match="no evaluations at or below -1 env steps"):
        compare([root / "tc"], png, config_from_run, max_env_steps=-1)


def test_compare_on_the_training_episodes_success_reads_the_logged_batches(tmp_path, saved_figure):
    # the deterministic policy never succeeds; the exploring one does from 40k (seed 0 always, seed 1 half the time)
    # seed 0 logged as scalars.csv, seed 1 in an older folder's TorchRL logs/: the same reader
    batches = range(4_000, 100_001, 4_000)  # a batch every 4k env steps, each logging its episodes' success
    for seed, rate in ((0, 1.0), (1, 0.5)):
        run_dir = tmp_path / "bp" / f"seed{seed}"
        write_run(run_dir, "behaviour_prior", "slippery_push", seed, lambda s: 0.0)
        if seed == 0:
            rows = "".join(f"{b},train/success_rate,{rate if b > 40_000 else 0.0}\n{b},hl/std,0.5\n" for b in batches)
            (run_dir / "scalars.csv").write_text("env_steps,key,value\n" + rows)
            continue
        scalars = run_dir / "logs" / "behaviour_prior_slippery_push" / "scalars" / "train"
        scalars.mkdir(parents=True)
        (scalars / "success_rate.csv").write_text("".join(f"{b},{rate if b > 40_000 else 0.0}\n" for b in batches))
    png = tmp_path / "train.png"
    assert main(["compare", str(tmp_path / "bp"), "--out", str(png), "--success", "train"]) == 0
    (push,) = saved_figure["lines"]
    # one point per evaluation: the mean of the batches since the one before; none before 0 steps
    assert list(push["behaviour_prior (2 seeds)"].get_ydata()) == pytest.approx(
        [float("nan"), 0.0, 0.0, 0.75, 0.75, 0.75], nan_ok=True
    )
    assert saved_figure["ylabels"] == ["success rate (training episodes)"]
    assert set(push) == {"behaviour_prior (2 seeds)", "untrained policy (deterministic evaluation)"}
    lines = png.with_suffix(".md").read_text().splitlines()
    assert "| slippery_push | behaviour_prior | 2 | 100k | 0.75 (0.50-1.00) | 0.75 | 60k | - |" in lines
    (
        tmp_path / "bp" / "seed1" / "logs" / "behaviour_prior_slippery_push" / "scalars" / "train" / "success_rate.csv"
    ).unlink()
    with pytest.raises(FileNotFoundError, match=r"seed1: no train/success_rate logged"):
        compare([tmp_path / "bp"], png, config_from_run, metric="train_success_rate")


def test_compare_refuses_to_average_runs_of_different_settings(root, capsys):
    write_run(root / "tc" / "reskill_ref" / "seed2", "reskill", "table_cleanup", 2, lambda s: 0.0, skills="block_ref")
    with pytest.raises(ValueError, match=r"differ in \['skills'\]"):
        collect_runs([root / "tc"], config_from_run)
    assert main(["compare", str(root / "nowhere"), "--out", str(root / "x.png")]) == 2
    assert "no run folder" in capsys.readouterr().err


def test_a_label_files_a_folders_runs_apart_from_their_algorithms_other_runs(root, tmp_path, saved_figure):
    # the same config as tc/reskill's seeds (runs made before a fix, say): unlabelled they would be averaged as seeds
    write_run(tmp_path / "old" / "seed0", "reskill", "table_cleanup", 0, lambda s: 0.0)
    assert set(collect_runs([root / "tc", tmp_path / "old"], config_from_run)["table_cleanup"]["reskill"]) == {
        root / "tc" / "reskill" / "seed0",
        root / "tc" / "reskill" / "seed1",
        tmp_path / "old" / "seed0",
    }
    png = tmp_path / "labelled.png"
    assert main(["compare", str(root / "tc"), f"reskill before the fix={tmp_path / 'old'}", "--out", str(png)]) == 0
    (cleanup,) = saved_figure["lines"]
    assert set(cleanup) == {"ppo (2 seeds)", "reskill (2 seeds)", "reskill before the fix (1 seed)", "untrained policy"}
    assert (
        "| table_cleanup | reskill before the fix | 1 | 100k | 0.00 (0.00-0.00) | 0.00 | - | - |"
        in png.with_suffix(".md").read_text()
    )
    eq = tmp_path / "a=b"  # an existing folder whose name holds "=" is a path, not a label
    write_run(eq / "seed0", "ppo", "slippery_push", 0, lambda s: 0.0)
    assert list(collect_runs([eq], config_from_run)["slippery_push"]) == ["ppo"]
    with pytest.raises(FileNotFoundError, match="no run folder .*nowhere"):
        collect_runs([f"label={tmp_path / 'nowhere'}"], config_from_run)
