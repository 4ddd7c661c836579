"""The skill-training loop: files, resume, refusals, pictures and the CLI."""

from __future__ import annotations

import shutil

import pytest
import torch

from reskill_rl.analysis.skill_plots import draw_skill_pictures
from reskill_rl.data import CollectConfig, collect
from reskill_rl.modules import load_skill_model
from reskill_rl.training import SkillTrainingConfig, train_skills

TINY = dict(
    steps=60, batch_size=32, val_every=30, val_windows=64, log_every=10, checkpoint_every=20, rollout_episodes=2
)


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("skills_data")
    collect(
        CollectConfig("reskill/FetchBlockSkills-v0", ("push", "pick_place"), episodes=40, shard_size=20),
        root / "block",
        progress=False,
    )
    collect(
        CollectConfig("reskill/FetchHookSkills-v0", ("hook",), episodes=6, shard_size=6), root / "hook", progress=False
    )
    return root


def test_a_run_writes_a_loadable_model_metrics_and_logs(datasets, tmp_path):
    metrics = train_skills(
        SkillTrainingConfig(**TINY), datasets / "block", tmp_path / "run", progress=False, draw=draw_skill_pictures
    )
    model, extra = load_skill_model(tmp_path / "run" / "skills.pt")
    assert model.state_dim == 22 and extra["steps"] == 60
    assert bool(model.normalizer.fitted)
    assert set(metrics) >= {"loss_reconstruction", "prior_nll"}
    rows = (tmp_path / "run" / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("step,") and [r.split(",")[0] for r in rows[1:]] == ["30", "60"]
    # the closed-loop check runs at the end only (rollout_every 5000 > 60 steps)
    column = rows[0].split(",").index("closed_loop_success")
    assert [r.split(",")[column] for r in rows[1:]][0] == "nan" and 0.0 <= metrics["closed_loop_success"] <= 1.0
    best = load_skill_model(tmp_path / "run" / "skills_best.pt")[1]
    assert (
        best["steps"] == 60
        and best["closed_loop_success"] == metrics["closed_loop_success"] == best["val"]["closed_loop_success"]
    )
    assert (tmp_path / "run" / "scalars.csv").is_file()
    assert (tmp_path / "run" / "reconstruction.png").stat().st_size > 10_000
    assert (tmp_path / "run" / "prior_skills.png").stat().st_size > 10_000
    torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=True)


def test_resume_continues_to_the_same_model_as_an_uninterrupted_run(datasets, tmp_path):
    config = SkillTrainingConfig(**TINY)
    train_skills(config, datasets / "block", tmp_path / "whole", progress=False)
    # a run killed after its step-40 checkpoint: keep that checkpoint, then resume
    short = SkillTrainingConfig(**{**TINY, "steps": 40})
    train_skills(short, datasets / "block", tmp_path / "killed", progress=False)
    (tmp_path / "killed" / "config.json").unlink()
    (tmp_path / "killed" / "skills.pt").unlink()
    shutil.copy(tmp_path / "whole" / "config.json", tmp_path / "killed" / "config.json")
    train_skills(config, datasets / "block", tmp_path / "killed", resume=True, progress=False)
    whole, _ = load_skill_model(tmp_path / "whole" / "skills.pt")
    resumed, _ = load_skill_model(tmp_path / "killed" / "skills.pt")
    for (name, a), (_, b) in zip(whole.state_dict().items(), resumed.state_dict().items(), strict=True):
        torch.testing.assert_close(a, b, msg=f"{name} differs after resume")
    steps = [int(r.split(",")[0]) for r in (tmp_path / "killed" / "metrics.csv").read_text().splitlines()[1:]]
    assert steps == [30, 40, 60]  # the first run validated at 30 and at its end, 40; resumed, 60


def test_runs_are_not_overwritten_and_mismatches_are_refused(datasets, tmp_path):
    config = SkillTrainingConfig(**TINY)
    train_skills(config, datasets / "block", tmp_path / "run", progress=False)
    with pytest.raises(FileExistsError, match="--resume"):
        train_skills(config, datasets / "block", tmp_path / "run", progress=False)
    with pytest.raises(ValueError, match="another config.*lr"):
        train_skills(
            SkillTrainingConfig(**{**TINY, "lr": 1e-3}),
            datasets / "block",
            tmp_path / "run",
            resume=True,
            progress=False,
        )
    with pytest.raises(ValueError, match=r"size 22.*size 43"):
        train_skills(config, datasets / "hook", tmp_path / "run", resume=True, progress=False)
    with pytest.raises(ValueError, match="unknown skill-training settings"):
        SkillTrainingConfig.from_dict({"learning_rate": 1e-3})


def test_train_skills_command(datasets, tmp_path, capsys):
    from reskill_rl.cli import main

    config = tmp_path / "tiny.yaml"
    config.write_text("\n".join(f"{k}: {v}" for k, v in TINY.items()))
    out = tmp_path / "cli_run"
    assert (
        main(
            [
                "train-skills",
                "--data",
                str(datasets / "hook"),
                "--out",
                str(out),
                "--config",
                str(config),
                "--steps",
                "30",
            ]
        )
        == 0
    )
    assert "prior NLL" in capsys.readouterr().out
    assert load_skill_model(out / "skills.pt")[0].state_dim == 43
    assert main(["train-skills", "--data", str(tmp_path / "missing"), "--out", str(tmp_path / "x")]) == 2
    assert "reskill collect" in capsys.readouterr().err


def test_ignored_fields_are_zeroed_and_raw_states_stay_raw(datasets, tmp_path):
    ignored = SkillTrainingConfig(**{**TINY, "rollout_episodes": 0, "ignore_fields": ["object_rot", "object_ang_vel"]})
    train_skills(ignored, datasets / "hook", tmp_path / "ignored", progress=False)
    model, _ = load_skill_model(tmp_path / "ignored" / "skills.pt")
    assert model.normalizer.constant[19:25].all()  # object_rot 19:22, object_ang_vel 22:25
    assert model.normalizer(torch.ones(43) * 1e3)[19:25].abs().max() == 0
    assert not model.normalizer.constant[25:40].all()
    raw = SkillTrainingConfig(**{**TINY, "rollout_episodes": 0, "normalize_states": False})
    train_skills(raw, datasets / "hook", tmp_path / "raw", progress=False)
    model, _ = load_skill_model(tmp_path / "raw" / "skills.pt")
    states = torch.randn(5, 43)
    assert not bool(model.normalizer.fitted) and torch.equal(model.normalizer(states), states)
    with pytest.raises(ValueError, match="no field 'object_spin'"):
        train_skills(
            SkillTrainingConfig(**{**TINY, "ignore_fields": ["object_spin"]}),
            datasets / "hook",
            tmp_path / "bad",
            progress=False,
        )
    assert not (tmp_path / "bad").exists()  # refused before anything was written
    with pytest.raises(ValueError, match="needs normalize_states"):
        SkillTrainingConfig(ignore_fields=["object_rot"], normalize_states=False)
