"""Franka Kitchen (appendix D): the task, Minari demonstrations into skill windows, kitchen skills,
and ReSkill and SPiRL on the task, end to end on a tiny Minari dataset the test makes itself and on
two scripted demonstrations (``reskill collect --controllers kitchen``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import OBS_ELEMENT_GOALS, OBS_ELEMENT_INDICES
from torchrl.envs.utils import check_env_specs

import reskill_rl  # noqa: F401  (registers the ids)
from reskill_rl import keys
from reskill_rl.envs import KITCHEN_LAYOUT, make_env
from reskill_rl.envs.kitchen import KITCHEN_TASKS

KITCHEN = "reskill/FrankaKitchen-v0"


def _put(env: gym.Env, task: str) -> None:
    """Move ``task``'s joints onto their goal (a test's shortcut for doing the sub-task)."""
    kitchen = env.unwrapped.kitchen
    qpos = kitchen.data.qpos.copy()
    qpos[OBS_ELEMENT_INDICES[task]] = OBS_ELEMENT_GOALS[task]
    kitchen.robot_env.set_state(qpos, np.zeros_like(kitchen.data.qvel))


def test_kitchen_torchrl_specs_state_and_horizon():
    assert gym.spec(KITCHEN).max_episode_steps == 280
    env = make_env(KITCHEN, seed=0, horizon=30)
    check_env_specs(env, seed=0)
    assert env.observation_spec[keys.STATE].shape == (59,) == (KITCHEN_LAYOUT.state_dim,)
    assert env.full_action_spec[env.action_key].shape == (9,)
    rollout = env.rollout(33, break_when_any_done=False)  # random joint velocities solve nothing
    assert rollout["next", "truncated"].squeeze(-1).nonzero().flatten().tolist() == [29]
    assert rollout["next", "reward"].sum() == 0 and not rollout["next", keys.SUCCESS].any()
    torch.testing.assert_close(rollout[keys.STATE], rollout[keys.OBSERVATION])


def test_kitchen_credits_sub_tasks_in_order_once_each():
    env = gym.make(KITCHEN)
    env.reset(seed=0)
    still = np.zeros(9, dtype=np.float32)
    _put(env, "kettle")  # out of order: nothing yet
    _, reward, terminated, _, info = env.step(still)
    assert (reward, terminated, info["tasks_completed"]) == (0.0, False, 0)
    _put(env, "microwave")  # the first sub-task: microwave and the kettle are credited now
    _, reward, terminated, _, info = env.step(still)
    assert (reward, terminated, info["tasks_completed"]) == (2.0, False, 2)
    _, reward, *_ = env.step(still)
    assert reward == 0.0  # credited once
    _put(env, "light switch")  # before the bottom burner: waits
    assert env.step(still)[1] == 0.0
    _put(env, "bottom burner")
    _, reward, terminated, _, info = env.step(still)
    assert (reward, terminated, info[keys.SUCCESS], info["tasks_completed"]) == (2.0, True, True, len(KITCHEN_TASKS))
    env.close()


def test_kitchen_renders_frames():
    env = gym.make(KITCHEN, render_mode="rgb_array", width=64, height=64)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (64, 64, 3) and frame.std() > 10


# -- demonstrations from Minari -----------------------------------------------------------------
MINARI_ID = "test/kitchen-tiny-v0"
EPISODE_LENGTHS = (40, 40, 30, 8)  # the last is shorter than H + 1 and is dropped


def _stack(items: list):
    """A list of (nested dict) observations as one (nested dict) of stacked arrays."""
    if isinstance(items[0], dict):
        return {key: _stack([item[key] for item in items]) for key in items[0]}
    return np.stack(items)


@pytest.fixture(scope="module")
def minari_root(tmp_path_factory):
    """A tiny Minari dataset of FrankaKitchen-v1 (as D4RL/kitchen/mixed-v2 is recorded: its four
    sub-tasks), smooth random joint velocities, written by Minari's own writer into a fresh
    ``MINARI_DATASETS_PATH``, which the tests of this module read."""
    import gymnasium_robotics
    import minari
    from minari.data_collector import EpisodeBuffer

    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MINARI_DATASETS_PATH", str(root))
        gym.register_envs(gymnasium_robotics)
        env = gym.make(
            "FrankaKitchen-v1", tasks_to_complete=list(KITCHEN_TASKS), max_episode_steps=max(EPISODE_LENGTHS)
        )
        rng = np.random.default_rng(0)
        buffers = []
        for episode, length in enumerate(EPISODE_LENGTHS):
            obs, _ = env.reset(seed=episode)
            observations, actions, rewards, terminations, truncations = [obs], [], [], [], []
            velocity = np.zeros(9)
            for _ in range(length):
                velocity = 0.8 * velocity + 0.2 * rng.uniform(-1, 1, 9)  # correlated, as a teleoperator's
                actions.append(velocity.astype(np.float32))
                obs, reward, terminated, truncated, _ = env.step(actions[-1])
                observations.append(obs)
                rewards.append(reward)
                terminations.append(terminated)
                truncations.append(truncated)
            buffers.append(
                EpisodeBuffer(
                    id=episode,
                    seed=episode,
                    observations=_stack(observations),
                    actions=np.stack(actions),
                    rewards=rewards,
                    terminations=terminations,
                    truncations=truncations,
                    infos={},
                )
            )
        minari.create_dataset_from_buffers(MINARI_ID, buffers, env=env, algorithm_name="smooth random joint velocities")
        env.close()
        yield root


@pytest.fixture(scope="module")
def kitchen_data(minari_root, tmp_path_factory):
    """``reskill collect --from-minari`` of the tiny dataset: the dataset folder."""
    from reskill_rl.cli import main

    out = tmp_path_factory.mktemp("data") / "kitchen"
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MINARI_DATASETS_PATH", str(minari_root))
        assert main(["collect", "--from-minari", MINARI_ID, "--out", str(out), "--shard-size", "2"]) == 0
    return out


def test_collect_from_minari_writes_skill_windows_of_the_episodes(minari_root, kitchen_data):
    import minari

    from reskill_rl.cli import main
    from reskill_rl.data import SkillDataset, load_steps

    manifest, steps, trajectories = load_steps(kitchen_data)
    assert manifest["config"]["env_id"] == KITCHEN and manifest["action_dim"] == 9 and manifest["complete"]
    assert manifest["shards"] == [0, 1] and manifest["counts"]["attempted"] == len(EPISODE_LENGTHS)
    assert trajectories["length"].tolist() == list(EPISODE_LENGTHS[:3])
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MINARI_DATASETS_PATH", str(minari_root))
        episodes = list(minari.load_dataset(MINARI_ID).iterate_episodes())
    for row, episode in zip(range(3), episodes, strict=False):  # states are the observations before each action
        start, length = int(trajectories["start"][row]), int(trajectories["length"][row])
        np.testing.assert_allclose(
            steps["states"][start : start + length].numpy(), episode.observations["observation"][:-1], rtol=1e-6
        )
        np.testing.assert_allclose(steps["actions"][start : start + length].numpy(), episode.actions)
    assert main(["collect", "--from-minari", MINARI_ID, "--out", str(kitchen_data)]) == 2  # never into a dataset
    data = SkillDataset(kitchen_data, horizon=10, split="train", val_fraction=0.34)
    batch = data.sample(5, torch.Generator().manual_seed(0))
    assert batch["states"].shape == (5, 10, 59) and batch["actions"].shape == (5, 10, 9)


def test_collect_from_minari_says_how_to_get_a_missing_dataset(tmp_path, monkeypatch, capsys):
    from reskill_rl.cli import main

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    assert main(["collect", "--from-minari", "D4RL/kitchen/mixed-v2", "--out", str(tmp_path / "data")]) == 2
    assert "`minari download D4RL/kitchen/mixed-v2`" in capsys.readouterr().err
    assert not (tmp_path / "data").exists()


# -- kitchen skills, then ReSkill and SPiRL on the task ------------------------------------------
TINY_RUN = {
    "env": {"horizon": 30},
    "env_steps": 240,
    "num_envs": 2,
    "eval_every": 120,
    "eval_episodes": 2,
    "final_eval_episodes": 2,
    "checkpoint_every": 240,
}
TINY_ALGO = {
    "reskill": {"skills_per_batch": 8},
    "spirl": {"frames_per_batch": 4, "update_after": 60, "batch_size": 8, "buffer_size": 100, "hidden": [32, 32]},
}


@pytest.fixture(scope="module")
def scripted_kitchen_data(tmp_path_factory):
    """``reskill collect --controllers kitchen`` of two episodes: the dataset folder."""
    from reskill_rl.cli import main

    out = tmp_path_factory.mktemp("data") / "kitchen_scripted"
    command = ["collect", "--env", KITCHEN, "--controllers", "kitchen", "--episodes", "2", "--out", str(out)]
    assert main([*command, "--shard-size", "2", "--workers", "1", "--seed", "0"]) == 0
    return out


@pytest.fixture(scope="module", params=["minari", "scripted"])
def kitchen_skills(request, tmp_path_factory):
    """``reskill train-skills`` with recipes/configs/skills/kitchen.yaml, 40 steps, on the tiny Minari
    dataset or the scripted demonstrations: the skills.pt."""
    from pathlib import Path

    from reskill_rl.cli import main

    kitchen_data = request.getfixturevalue("kitchen_data" if request.param == "minari" else "scripted_kitchen_data")
    out = tmp_path_factory.mktemp("skills") / "kitchen"
    recipe = Path(__file__).resolve().parents[1] / "recipes" / "configs" / "skills" / "kitchen.yaml"
    assert (
        main(["train-skills", "--data", str(kitchen_data), "--out", str(out), "--config", str(recipe), "--steps", "40"])
        == 0
    )
    return out / "skills.pt"


def test_kitchen_skill_model_reads_the_59_d_state_and_decodes_joint_velocities(kitchen_skills):
    from reskill_rl.modules import load_skill_model

    model, extra = load_skill_model(kitchen_skills)
    assert (model.state_dim, model.action_dim, model.horizon) == (59, 9, 10)
    assert extra["steps"] == 40 and np.isfinite(extra["val"]["loss_reconstruction"])


@pytest.mark.parametrize("algo", ["reskill", "spirl"])
def test_reskill_and_spirl_train_on_the_kitchen_from_its_skills(algo, kitchen_skills, tmp_path):
    import json

    from reskill_rl.cli import main

    overlay = tmp_path / "tiny.yaml"
    overlay.write_text(json.dumps({**TINY_RUN, **TINY_ALGO[algo]}))  # json is yaml
    run = tmp_path / algo
    assert (
        main(
            [
                "train",
                "--algo",
                algo,
                "--task",
                "kitchen",
                "--skills",
                str(kitchen_skills),
                "--out",
                str(run),
                "--config",
                str(overlay),
                "--seed",
                "0",
            ]
        )
        == 0
    )
    summary = json.loads((run / "summary.json").read_text())
    assert summary["env_steps"] >= TINY_RUN["env_steps"]
    config = json.loads((run / "config.json").read_text())
    assert config["task"] == "kitchen" and config["skills"] == str(kitchen_skills)
    evaluations = (run / "metrics.csv").read_text().splitlines()[1:]
    assert len(evaluations) >= 2  # every eval_every env steps, and at the end


def test_the_kitchen_defaults_to_its_shipped_skills_and_refuses_another_familys(capsys, tmp_path):
    from reskill_rl.cli import main
    from reskill_rl.shipped import SKILLS_DIR, resolve_skills

    assert resolve_skills(None, KITCHEN) == SKILLS_DIR / "kitchen.pt"
    assert main(["train", "--task", "kitchen", "--skills", "block", "--out", str(tmp_path / "run")]) == 2
    assert "serves the block tasks" in capsys.readouterr().err
