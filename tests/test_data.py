"""Demonstration collection (shards, workers, resume) and the skill-window dataset."""

from __future__ import annotations

import json
import shutil

import pytest
import torch

from reskill_rl.data import CollectConfig, SkillDataset, collect
from reskill_rl.data.format import MANIFEST, shard_dir

BLOCK = "reskill/FetchBlockSkills-v0"


def small_config(**changes) -> CollectConfig:
    values = dict(env_id=BLOCK, controllers=("push", "pick_place"), episodes=120, shard_size=30, seed=7)
    values.update(changes)
    return CollectConfig(**values)


@pytest.fixture(scope="module")
def two_worker_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "two_workers"
    manifest = collect(small_config(), out, workers=2, progress=False)
    return out, manifest


def test_two_workers_write_a_dataset_that_reloads(two_worker_dataset):
    out, manifest = two_worker_dataset
    assert manifest["complete"] and manifest["shards"] == [0, 1, 2, 3]
    counts = manifest["counts"]
    assert counts["attempted"] == 120
    assert sum(c["attempted"] for c in counts["controllers"].values()) == 120
    assert all(c["attempted"] > 20 for c in counts["controllers"].values())  # both controllers used
    data = SkillDataset(out, horizon=10, val_fraction=0.05)
    val = SkillDataset(out, horizon=10, split="val", val_fraction=0.05)
    assert data.trajectories.shape[0] + val.trajectories.shape[0] == counts["kept"]
    assert set(data.trajectories["episode"].tolist()).isdisjoint(val.trajectories["episode"].tolist())
    assert (data.trajectories["length"] >= 11).all()  # only trajectories longer than H were kept
    batch = data.sample(64, torch.Generator().manual_seed(0))
    assert batch["states"].shape == (64, 10, 22)
    assert batch["actions"].shape == (64, 10, 4) and batch["raw_actions"].shape == (64, 10, 4)
    assert batch["actions"].abs().max() <= 1.0
    torch.testing.assert_close(batch["actions"], batch["raw_actions"].clamp(-1, 1))


def test_windows_never_cross_a_trajectory_boundary(two_worker_dataset):
    out, _ = two_worker_dataset
    data = SkillDataset(out, horizon=10)
    ends = data.trajectories["start"] + data.trajectories["length"]
    owner = torch.searchsorted(data.trajectories["start"], data.window_starts, right=True) - 1
    assert (data.window_starts + 10 <= ends[owner]).all()
    # every valid start is there once: sum over trajectories of (T - H + 1)
    assert len(data) == int((data.trajectories["length"] - 9).sum())
    # and consecutive states of a window follow each other in time
    window = data.windows(torch.arange(len(data)))
    step = (window["states"][:, 1:, :3] - window["states"][:, :-1, :3]).norm(dim=-1)
    assert step.max() < 0.06  # the gripper moves at most 5 cm per step; a jump would be a reset


def test_same_seed_same_data_whatever_the_worker_count(two_worker_dataset, tmp_path):
    out, _ = two_worker_dataset
    collect(small_config(), tmp_path / "one_worker", workers=1, progress=False)
    a, b = SkillDataset(out), SkillDataset(tmp_path / "one_worker")
    assert torch.equal(a.steps["states"], b.steps["states"])
    assert torch.equal(a.steps["actions"], b.steps["actions"])
    collect(small_config(seed=8, episodes=30), tmp_path / "other_seed", workers=1, progress=False)
    c = SkillDataset(tmp_path / "other_seed")
    assert not torch.equal(a.steps["states"][:100], c.steps["states"][:100])


def test_resume_after_a_killed_run_gives_the_same_counts(two_worker_dataset, tmp_path):
    out, manifest = two_worker_dataset
    killed = tmp_path / "killed"
    shutil.copytree(out, killed)
    # a run killed mid-way: two shards missing, one half-written, the manifest of an earlier moment
    shutil.rmtree(shard_dir(killed, 1))
    shard_dir(killed, 3).rename(shard_dir(killed, 3).parent / ".tmp_shard_00003")
    stale = json.loads((killed / MANIFEST).read_text())
    stale.update(complete=False, shards=[0, 2])
    (killed / MANIFEST).write_text(json.dumps(stale))
    with pytest.raises(ValueError, match="incomplete"):
        SkillDataset(killed)
    with pytest.raises(FileExistsError, match="--resume"):
        collect(small_config(), killed, workers=1, progress=False)
    resumed = collect(small_config(), killed, workers=1, resume=True, progress=False)
    timeless = lambda counts: {k: v for k, v in counts.items() if k != "seconds"}  # noqa: E731
    assert timeless(resumed["counts"]) == timeless(manifest["counts"]) and resumed["complete"]
    assert torch.equal(SkillDataset(killed).steps["states"], SkillDataset(out).steps["states"])
    assert not list((killed / "shards").glob(".tmp_*"))


def test_a_finished_dataset_is_never_rewritten_silently(two_worker_dataset, tmp_path):
    out, _ = two_worker_dataset
    before = (out / MANIFEST).read_text()
    with pytest.raises(ValueError, match="another config.*seed"):
        collect(small_config(seed=99), out, workers=1, resume=True, progress=False)
    reference_lift = {"pick_place": {"max_lift": 0.1, "release_above_goal": True}}
    with pytest.raises(ValueError, match="another config.*controller_settings.*0.1"):
        collect(small_config(controller_settings=reference_lift), out, workers=1, resume=True, progress=False)
    with pytest.raises(FileExistsError, match="already holds a dataset"):
        collect(small_config(), out, workers=1, progress=False)
    assert (out / MANIFEST).read_text() == before
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not a dataset folder"):
        collect(small_config(), tmp_path, workers=1, progress=False)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_bad_datasets_are_named(two_worker_dataset, tmp_path):
    out, _ = two_worker_dataset
    with pytest.raises(FileNotFoundError, match="reskill collect"):
        SkillDataset(tmp_path / "nothing")
    broken = tmp_path / "broken"
    shutil.copytree(out, broken)
    victim = next(p for p in shard_dir(broken, 2).rglob("*.memmap"))
    victim.write_bytes(b"")  # a truncated file
    with pytest.raises(ValueError, match="shard_00002"):
        SkillDataset(broken)
    shutil.rmtree(shard_dir(broken, 2))
    with pytest.raises(FileNotFoundError, match="shard_00002"):
        SkillDataset(broken)
    manifest = json.loads((out / MANIFEST).read_text())
    for change, message in (
        ({"format_version": 0}, "format version"),
        ({"layout": {**manifest["layout"], "state_dim": 25}}, "layout"),
    ):
        other = tmp_path / f"changed_{message.replace(' ', '_')}"
        shutil.copytree(out, other)
        (other / MANIFEST).write_text(json.dumps({**manifest, **change}))
        with pytest.raises(ValueError, match=message):
            SkillDataset(other)


def test_collect_config_is_validated():
    with pytest.raises(ValueError, match="hook layout"):
        CollectConfig(env_id="reskill/FetchHookSkills-v0", controllers=("push",), episodes=10)
    with pytest.raises(ValueError, match="unknown controller"):
        CollectConfig(env_id=BLOCK, controllers=("magic",), episodes=10)
    with pytest.raises(ValueError, match="episodes"):
        CollectConfig(env_id=BLOCK, controllers=("push",), episodes=0)
    with pytest.raises(ValueError, match="does not use"):
        CollectConfig(
            env_id=BLOCK, controllers=("push",), episodes=10, controller_settings={"pick_place": {"max_lift": 0.1}}
        )
    with pytest.raises(ValueError, match="max_lift"):
        CollectConfig(
            env_id=BLOCK,
            controllers=("pick_place",),
            episodes=10,
            controller_settings={"pick_place": {"max_lift": 2.0}},
        )
    with pytest.raises(ValueError, match="does not take"):
        CollectConfig(
            env_id=BLOCK, controllers=("pick_place",), episodes=10, controller_settings={"pick_place": {"height": 0.1}}
        )
    # the manifest records every setting of the controllers used, defaults included
    assert small_config().controller_settings == {
        "pick_place": {"max_lift": 0.03, "release_above_goal": False, "release_radius": 0.032}
    }


def test_collect_command(tmp_path, capsys):
    from reskill_rl.cli import main

    out = tmp_path / "hook"
    args = [
        "collect",
        "--env",
        "reskill/FetchHookSkills-v0",
        "--controllers",
        "hook",
        "--episodes",
        "4",
        "--shard-size",
        "2",
        "--out",
        str(out),
        "--workers",
        "1",
    ]
    assert main(args) == 0
    assert "4 trajectories" in capsys.readouterr().out or SkillDataset(out).trajectories.shape[0] >= 3
    assert SkillDataset(out, val_fraction=0.25).state_dim == 43
    assert main(args) == 2  # a second run into the same folder says so instead of rewriting it
    assert "--resume" in capsys.readouterr().err
    block = ["collect", "--env", BLOCK, "--controllers", "push,pick_place", "--episodes", "2", "--workers", "1"]
    assert main([*block, "--out", str(tmp_path / "ref"), "--pick-place-style", "reference", "--max-lift", "0.12"]) == 0
    settings = json.loads((tmp_path / "ref" / MANIFEST).read_text())["config"]["controller_settings"]["pick_place"]
    assert settings["max_lift"] == 0.12 and settings["release_above_goal"] is True
    assert (
        main(
            [
                "collect",
                "--env",
                BLOCK,
                "--controllers",
                "push",
                "--episodes",
                "2",
                "--out",
                str(tmp_path / "x"),
                "--max-lift",
                "0.1",
            ]
        )
        == 2
    )
    assert "pick_place" in capsys.readouterr().err


def test_replaying_the_stored_actions_from_the_reset_seed_repeats_the_trajectory(two_worker_dataset):
    import gymnasium as gym
    import numpy as np

    out, _ = two_worker_dataset
    data = SkillDataset(out)
    env = gym.make(BLOCK)
    for i in (0, 5):
        start, length = int(data.trajectories["start"][i]), int(data.trajectories["length"][i])
        obs, _ = env.reset(seed=int(data.trajectories["reset_seed"][i]))
        for t in range(length):
            state = np.concatenate([obs["observation"], obs["desired_goal"]]).astype(np.float32)
            np.testing.assert_allclose(state, data.steps["states"][start + t].numpy(), atol=1e-6)
            obs, *_ = env.step(data.steps["actions"][start + t].numpy())
