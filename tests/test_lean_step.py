"""``FetchTaskEnv.step`` against gymnasium-robotics' own step path, side by side, bit for bit.

The lean step (ids resolved at model load, no per-step name lookups, no unused
``compute_reward``) must not change a single output. :class:`GymRoboticsPath` restores the path
the envs took before: gymnasium-robotics' ``BaseRobotEnv.step`` with its Fetch ``_set_action``
and ``_step_callback``, one ``mat2euler`` per site, wrapped in the project's instability check as
first written. Both envs get the same seeds and the same random actions (float32 and float64, some beyond the [-1, 1]
clip), and each rollout also blows the simulator up twice (a huge velocity, then a NaN) so the
truncation path is compared too. No stored data: the reference runs in the test.
"""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium_robotics.envs.fetch import MujocoFetchEnv
from gymnasium_robotics.utils import rotations

import reskill_rl  # noqa: F401  (registers the ids)
from reskill_rl import keys
from reskill_rl.envs.fetch_base import INSTABILITY_WARNINGS, MAX_STATE
from reskill_rl.envs.scene import BLOCK_HALF
from reskill_rl.envs.tasks import PyramidStackEnv

CASES = [  # (env id, overrides)
    ("reskill/FetchBlockSkills-v0", {}),
    ("reskill/FetchHookSkills-v0", {}),
    ("reskill/SlipperyPush-v0", {}),
    ("reskill/TableCleanup-v0", {}),
    ("reskill/TableCleanup-v0", {"reward_style": "reference"}),
    ("reskill/PyramidStack-v0", {"reward_style": "reference"}),
    ("reskill/PyramidStack-v0", {"reward_style": "staged"}),
    ("reskill/PyramidStack-v0", {"reward_style": "potential"}),
    ("reskill/ComplexHook-v0", {}),
]


class GymRoboticsPath:
    """Mixin: the step as it ran through gymnasium-robotics before the lean step."""

    def step(self, action):
        action = np.asarray(action)
        warnings = self._instability_warnings()
        obs, _, terminated, truncated, info = MujocoFetchEnv.step(self, action)
        state = np.concatenate([self.data.qpos, self.data.qvel])
        if self._instability_warnings() > warnings or not np.isfinite(state).all() or np.abs(state).max() > MAX_STATE:
            info = {**info, "is_success": False, keys.UNSTABLE: True}
            return {name: value.copy() for name, value in self._last_obs.items()}, 0.0, terminated, True, info
        self._last_obs = obs
        sparse = self.config.get("reward_style", "sparse") == "sparse"
        reward = float(info["is_success"]) if sparse else self._shaped_reward(info["is_success"])
        return obs, reward, terminated, truncated, {**info, keys.UNSTABLE: False}

    def _set_action(self, action):
        MujocoFetchEnv._set_action(self, action)

    def _hold_fingers(self):
        MujocoFetchEnv._step_callback(self)

    def site_eulers(self, sites):
        return np.stack([rotations.mat2euler(self.data.site_xmat[site].reshape(3, 3)) for site in sites])

    def _instability_warnings(self):
        return sum(int(self.data.warning[warning].number) for warning in INSTABILITY_WARNINGS)


def reference_env(env_id: str, overrides: dict) -> gym.Env:
    cls = gym.make(env_id).unwrapped.__class__
    ref = type(f"GymRobotics{cls.__name__}", (GymRoboticsPath, cls), {})(**overrides)
    return gym.wrappers.TimeLimit(ref, max_episode_steps=gym.spec(env_id).max_episode_steps)


def assert_same(lean, ref, where: str) -> None:
    """Equal in type, dtype, shape and every bit (NaN included)."""
    assert type(lean) is type(ref), f"{where}: {type(lean)} != {type(ref)}"
    if isinstance(lean, tuple):
        assert len(lean) == len(ref), f"{where}: {len(lean)} != {len(ref)} items"
        for i, (a, b) in enumerate(zip(lean, ref, strict=True)):
            assert_same(a, b, f"{where}[{i}]")
    elif isinstance(lean, dict):
        assert list(lean) == list(ref), f"{where}: keys {list(lean)} != {list(ref)}"
        for key in lean:
            assert_same(lean[key], ref[key], f"{where}[{key!r}]")
    elif isinstance(lean, np.ndarray):
        assert (lean.dtype, lean.shape) == (ref.dtype, ref.shape), (
            f"{where}: {lean.dtype}{lean.shape} != {ref.dtype}{ref.shape}"
        )
        assert lean.tobytes() == ref.tobytes(), f"{where}: {lean} != {ref}"
    else:
        assert np.asarray(lean).tobytes() == np.asarray(ref).tobytes(), f"{where}: {lean!r} != {ref!r}"


def blow_up(env: gym.Env, how: str) -> None:
    data = env.unwrapped.data
    if how == "velocity":  # beyond MAX_STATE, short of MuJoCo's own warnings
        data.qvel[env.unwrapped.model.jnt_dofadr[env.unwrapped.model.njnt - 1]] = 2 * MAX_STATE
    else:
        data.qpos[-1] = np.nan  # MuJoCo warns (bad qpos) and resets the state


def put_block_on_goal(env: gym.Env) -> None:
    """Move the block onto the goal (on the blue block in Pyramid Stack), turned about all three
    axes, so success, the reference rewards and the hook tasks' Euler angles are not all zero."""
    env = env.unwrapped
    pos = np.array(env.goal)
    if isinstance(env, PyramidStackEnv):
        pos[2] += env.BLUE_HALF + BLOCK_HALF
    env.set_free_joint("object0:joint", pos, np.array([0.9, 0.1, 0.2, 0.3]) / np.linalg.norm([0.9, 0.1, 0.2, 0.3]))


@pytest.mark.parametrize(
    "env_id, overrides", CASES, ids=["-".join([e.split("/")[1], *map(str, o.values())]) for e, o in CASES]
)
def test_lean_step_matches_gymnasium_robotics_bit_for_bit(env_id, overrides):
    lean, ref = gym.make(env_id, **overrides), reference_env(env_id, overrides)
    assert lean.unwrapped._dt == lean.unwrapped.dt
    rng = np.random.default_rng(7)
    unstable, successes, rewards = 0, 0, set()
    # Episode 0 runs to the time limit, the block put on the goal at step 10; episodes 1 and 2
    # are cut short by a blow-up at step 5.
    for episode, (dtype, blow) in enumerate([(np.float32, None), (np.float64, "velocity"), (np.float32, "nan")]):
        outputs = lean.reset(seed=100 + episode), ref.reset(seed=100 + episode)
        assert_same(*outputs, f"reset {episode}")
        for t in range(gym.spec(env_id).max_episode_steps):
            if blow and t == 5:
                blow_up(lean, blow), blow_up(ref, blow)
            if not blow and t == 10:
                put_block_on_goal(lean), put_block_on_goal(ref)
            action = rng.uniform(-1.2, 1.2, size=4).astype(dtype)
            lean_out, ref_out = lean.step(action), ref.step(action.copy())
            assert_same(lean_out, ref_out, f"episode {episode} step {t}")
            successes += lean_out[4]["is_success"]
            rewards.add(lean_out[1])
            if lean_out[2] or lean_out[3]:
                unstable += lean_out[4][keys.UNSTABLE]
                break
        assert t == (5 if blow else gym.spec(env_id).max_episode_steps - 1)
    assert unstable == 2
    assert successes > 0 and len(rewards) > 1, (successes, rewards)


@pytest.mark.parametrize(
    "action, words",
    [
        (np.zeros(3), "shape (4,)"),
        (np.zeros((1, 4)), "shape (4,)"),
        (np.zeros(4, dtype=bool), "of bool"),
        (np.zeros(4, dtype=complex), "of complex128"),
        (np.array(["a"] * 4), "<U1"),
        ([0.0, np.nan, 0.0, 0.0], "non-finite"),
    ],
)
def test_bad_actions_are_refused_with_a_one_line_error(action, words):
    env = gym.make("reskill/FetchBlockSkills-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=re.escape(words)):
        env.step(action)


def test_integer_and_half_precision_actions_are_taken():
    env = gym.make("reskill/FetchBlockSkills-v0")
    start = env.reset(seed=0)[0]["observation"][:3]  # grip_pos
    for dtype in (np.int64, np.uint8, np.float16):
        grip = env.step(np.array([1, 0, 0, 1], dtype=dtype))[0]["observation"][:3]
    assert grip[0] - start[0] > 0.05 and np.abs(grip[1:] - start[1:]).max() < 0.02, grip - start
