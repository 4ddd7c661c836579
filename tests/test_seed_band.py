"""The committed seeds' band: computed from a results store, shipped as a file that matches the store,
and drawn behind a run's learning curve (or said to be missing)."""

import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from reskill_rl.analysis.learning_curves import NO_BAND
from reskill_rl.analysis.seed_bands import (
    BANDS,
    committed_band,
    format_bands,
    plot_against_seeds,
    read_seed_bands,
    seed_bands,
    skills_of,
    write_seed_bands,
)
from reskill_rl.cli.recipes import ALGOS, config_from_run
from reskill_rl.envs.registration import figure5_task_names
from reskill_rl.training.reskill_config import ReSkillConfig

ROOT = Path(__file__).resolve().parents[1]
STORE = ROOT / "benchmarks" / "results"


def write_run(run_dir: Path, success: list[float], config: dict, finished: bool = True) -> None:
    """A stored run: ``success[i]`` at ``i * 20k`` env steps, its ``config.json``, and a summary at
    its last evaluation when ``finished``."""
    run_dir.mkdir(parents=True)
    lines = ["env_steps,success_rate,episode_return,residual_weight,wall_time_s"]
    lines += [f"{i * 20_000},{rate},0.0,0.5,{i}" for i, rate in enumerate(success)]
    (run_dir / "metrics.csv").write_text("\n".join(lines) + "\n")
    (run_dir / "config.json").write_text(json.dumps(config))
    if finished:
        (run_dir / "summary.json").write_text(json.dumps({"env_steps": (len(success) - 1) * 20_000}))


@pytest.fixture
def root(tmp_path: Path) -> Path:
    """slippery_push: ReSkill (``block``, default skills) seeds 0 and 1 (seed 1 one evaluation
    longer), seed 2 in progress; PPO seed 0; ``block_ref`` (other skills, not Figure 5's)."""
    push = tmp_path / "store" / "slippery_push"
    reskill = {"algo": "reskill", "task": "slippery_push", "skills": None}
    write_run(push / "block" / "seed0", [0.0, 0.25, 0.5], reskill)
    write_run(push / "block" / "seed1", [0.1, 0.75, 0.9, 1.0], reskill)
    write_run(push / "block" / "seed2", [1.0, 1.0, 1.0], reskill, finished=False)
    write_run(push / "ppo" / "seed0", [0.0, 0.05], {"algo": "ppo", "task": "slippery_push"})
    write_run(push / "block_ref" / "seed0", [0.0, 0.5], {**reskill, "skills": "block_ref"})
    return tmp_path / "store"


def test_the_band_is_the_mean_min_and_max_over_the_finished_seeds(root: Path):
    bands = seed_bands(root, ["reskill", "ppo"])
    assert [(b.task, b.method, b.skills, b.setting, b.seeds) for b in bands] == [
        ("slippery_push", "reskill", "block", "block", 2),
        ("slippery_push", "ppo", "", "ppo", 1),
    ]
    reskill = bands[0]
    assert reskill.env_steps.tolist() == [0, 20_000, 40_000]  # the steps both seeds reached
    np.testing.assert_allclose(reskill.mean, [0.05, 0.5, 0.7])
    np.testing.assert_allclose(reskill.low, [0.0, 0.25, 0.5])
    np.testing.assert_allclose(reskill.high, [0.1, 0.75, 0.9])
    assert reskill.label == "committed seeds (2): mean, min-max"


def test_the_file_reads_back_and_a_run_finds_its_band_by_task_method_and_skills(root: Path, tmp_path: Path):
    path = write_seed_bands(root, ["reskill", "ppo"], tmp_path / "bands.csv")
    assert path.read_text().splitlines()[:3] == [
        "task,method,skills,setting,seeds,env_steps,mean,min,max",
        "slippery_push,reskill,block,block,2,0,0.0500,0.0000,0.1000",
        "slippery_push,reskill,block,block,2,20000,0.5000,0.2500,0.7500",
    ]
    assert format_bands(read_seed_bands(path)) == path.read_text()
    band = committed_band("slippery_push", "reskill", "block", path)
    np.testing.assert_allclose(band.mean, [0.05, 0.5, 0.7])
    assert committed_band("slippery_push", "ppo", "", path).seeds == 1
    assert committed_band("slippery_push", "reskill", "block_ref", path) is None
    assert committed_band("table_cleanup", "reskill", "block", path) is None


def test_skills_resolve_to_the_tasks_default():
    assert skills_of({"task": "complex_hook", "skills": None}) == "hook"
    assert skills_of({"task": "slippery_push", "skills": "runs/mine/skills.pt"}) == "runs/mine/skills.pt"
    assert skills_of({"task": "slippery_push", "algo": "sac"}) == ""


@pytest.mark.skipif(not STORE.is_dir(), reason="no results store (an installed package)")
def test_the_shipped_bands_are_what_the_store_gives():
    """Regenerate with ``python benchmarks/plot_results.py`` when this fails after a run finished."""
    assert BANDS.read_text() == format_bands(seed_bands(STORE, list(ALGOS))), "python benchmarks/plot_results.py"


@pytest.mark.skipif(not STORE.is_dir(), reason="no results store (an installed package)")
def test_every_band_is_of_runs_of_its_method():
    for band in read_seed_bands():
        for run in sorted((STORE / band.task / band.setting).glob("seed*/summary.json"))[:1]:
            assert config_from_run(run.parent).method == band.method, band


def test_the_shipped_bands_cover_the_four_tasks_and_the_quickstart():
    bands = read_seed_bands()
    assert {b.task for b in bands} == set(figure5_task_names())
    assert {(b.task, b.method) for b in bands} >= {(task, "reskill") for task in figure5_task_names()}
    quickstart = ReSkillConfig.for_task("slippery_push", env_steps=500_000, eval_every=33_333, workers=1)
    band = committed_band(quickstart.task, quickstart.method, skills_of(quickstart.to_dict()))
    assert band is not None and band.setting == "block" and band.seeds >= 3
    assert np.all((band.low <= band.mean + 1e-9) & (band.mean <= band.high + 1e-9))


def test_a_run_is_drawn_over_its_band_or_says_it_has_none(root: Path, tmp_path: Path, monkeypatch):
    legends = []
    savefig = Figure.savefig

    def record(fig, *args, **kwargs):
        legends.append([text.get_text() for ax in fig.axes if ax.get_legend() for text in ax.get_legend().get_texts()])
        return savefig(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", record)
    bands = write_seed_bands(root, ["reskill", "ppo"], tmp_path / "bands.csv")
    run = root / "slippery_push" / "block" / "seed1"
    config = json.loads((run / "config.json").read_text())
    with_band = plot_against_seeds(run, tmp_path / "a.png", config, "reskill", "mine", path=bands)
    mine = {**config, "skills": "runs/mine/skills.pt"}
    without = plot_against_seeds(run, tmp_path / "b.png", mine, "reskill", "mine", path=bands)
    assert with_band.stat().st_size > 10_000 and without.stat().st_size > 10_000
    assert legends == [["committed seeds (2): mean, min-max", "mine (1 seed)"], ["mine (1 seed)", NO_BAND]]


def test_reskill_train_draws_its_curve_against_the_seeds(tmp_path: Path, capsys):
    """A tiny PPO run through the command: its ``learning_curve.png`` and where it is printed."""
    from reskill_rl.cli import main

    overlay = tmp_path / "tiny.yaml"
    tiny = {"env": {"horizon": 20}, "num_envs": 2, "eval_every": 200, "eval_episodes": 2, "final_eval_episodes": 2}
    overlay.write_text(json.dumps({**tiny, "checkpoint_every": 200, "frames_per_batch": 200, "normalizer_steps": 40}))
    run = tmp_path / "run"
    argv = ["train", "--algo", "ppo", "--task", "slippery_push", "--out", str(run), "--env-steps", "400"]
    assert main([*argv, "--config", str(overlay)]) == 0
    assert (run / "learning_curve.png").is_file() and str(run / "learning_curve.png") in capsys.readouterr().out
