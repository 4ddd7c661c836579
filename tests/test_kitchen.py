"""Franka Kitchen (appendix D): the task, Minari demonstrations into skill windows, kitchen skills,
and ReSkill and SPiRL on the task, end to end on a tiny Minari dataset the test makes itself."""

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
