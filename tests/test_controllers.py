"""Scripted controllers and their Perlin noise."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import reskill_rl  # noqa: F401
from reskill_rl.controllers import ControllerPolicy, PerlinNoise, PerlinNoiseConfig, PushController, make_controller
from reskill_rl.data.episodes import episode_rng, seeded_episode
from reskill_rl.envs import make_env


@pytest.mark.parametrize(
    "name, env_id, episodes, at_least",
    [
        ("push", "reskill/FetchBlockSkills-v0", 12, 10),
        ("pick_place", "reskill/FetchBlockSkills-v0", 12, 10),
        ("hook", "reskill/FetchHookSkills-v0", 6, 5),
    ],
)
def test_clean_controllers_reach_their_goal_on_the_collection_env(name, env_id, episodes, at_least):
    env = gym.make(env_id)
    controller = make_controller(name)
    wins = [
        seeded_episode(env, controller, episode_rng(0, e), None, stop_on_success=True).success for e in range(episodes)
    ]
    assert sum(wins) >= at_least


def test_pick_and_place_never_lifts_the_block_more_than_3_cm():
    env = gym.make("reskill/FetchBlockSkills-v0")
    controller = make_controller("pick_place")
    highest = 0.0
    for e in range(6):
        episode = seeded_episode(env, controller, episode_rng(1, e), None, stop_on_success=False)
        highest = max(highest, float(episode.states[:, 12].max()))  # object z
    assert 0.425 + 0.005 < highest <= 0.425 + 0.03 + 0.005  # it does lift, but no more than 3 cm


def test_the_reference_style_pick_and_place_carries_the_block_high_and_drops_it_over_the_goal():
    env = gym.make("reskill/FetchBlockSkills-v0")
    controller = make_controller("pick_place", max_lift=0.10, release_above_goal=True)
    dropped = 0
    for e in range(8):
        episode = seeded_episode(env, controller, episode_rng(1, e), None, stop_on_success=True)
        block, goal, fingers = episode.states[:, 10:13], episode.states[:, 19:22], episode.states[:, 3:5].sum(1)
        lift = block[:, 2] - 0.425
        opens = np.flatnonzero(
            (episode.actions[:, 3] > 0) & (fingers < 0.052) & (lift > 0.06)
        )  # opening, block held high
        over_goal = len(opens) and np.linalg.norm(block[opens[0], :2] - goal[opens[0], :2]) < 0.035
        dropped += bool(lift.max() >= 0.08 and over_goal and episode.success)
    assert dropped >= 6  # most clean episodes: lifted >= 8 cm, released over the goal from there, landed on it


def test_push_controller_fails_on_the_slippery_table_where_it_succeeds_on_the_collection_table():
    def final_success(env_id):
        env = gym.make(env_id)
        return np.mean(
            [
                seeded_episode(env, PushController(), episode_rng(2, e), None, stop_on_success=False).success
                for e in range(8)
            ]
        )

    assert final_success("reskill/FetchBlockSkills-v0") >= 0.75
    assert final_success("reskill/SlipperyPush-v0") <= 0.25


def test_controller_refuses_a_state_of_the_wrong_layout():
    with pytest.raises(ValueError, match=r"\(43,\)"):
        make_controller("hook")(np.zeros(22))
    with pytest.raises(ValueError, match="unknown controller"):
        make_controller("teleport")


def test_noise_is_smooth_starts_at_zero_and_differs_across_trajectories():
    rng = np.random.default_rng(0)
    noises = [PerlinNoise(100, rng).values for _ in range(20)]
    for values in noises:
        assert values.shape == (100, 3)
        np.testing.assert_allclose(values[0], 0.0)  # the reference's drift starts at exactly 0
        assert np.abs(np.diff(values, axis=0)).max() < 0.01  # small step-to-step change
    assert np.abs(noises[0][-1]).max() > 0.01  # but it does drift
    assert len({tuple(np.sign(v[-1]).tolist()) for v in noises}) > 1
    strong = PerlinNoiseConfig(amplitude=1.0, time_scale=0.01, octaves=3, random_offset=True)
    values = PerlinNoise(200, np.random.default_rng(1), strong).values
    assert np.abs(values[0]).max() > 0  # a random offset starts elsewhere
    assert np.abs(np.diff(values, axis=0)).max() < 0.25 < np.ptp(values, axis=0).max()


def test_noise_is_seeded():
    a = PerlinNoise(50, np.random.default_rng(5)).values
    np.testing.assert_array_equal(a, PerlinNoise(50, np.random.default_rng(5)).values)
    assert a.shape == (50, 3)


@pytest.mark.parametrize("action_dim", [4, 9])
def test_controller_policy_adds_the_noise_to_the_first_three_entries_of_any_action_size(action_dim):
    """Fetch's dx, dy, dz (not the gripper), the kitchen arm's first three joints: as collect does."""
    from tensordict import TensorDict

    policy = ControllerPolicy(lambda state: np.zeros(action_dim), PerlinNoiseConfig(amplitude=1.0), seed=3)
    data = TensorDict(
        {
            "state": torch.zeros(2, 10),
            "is_init": torch.ones(2, 1, dtype=torch.bool),
            "step_count": torch.full((2, 1), 30),
        },
        batch_size=[2],
    )
    action = policy(data)["action"]
    rng = np.random.default_rng(3)
    expected = [PerlinNoise(1000, rng, PerlinNoiseConfig(amplitude=1.0)).values[30] for _ in range(2)]
    assert action.shape == (2, action_dim)
    np.testing.assert_allclose(action[:, :3].numpy(), np.clip(expected, -1, 1), rtol=1e-6)
    assert (action[:, 3:] == 0).all() and action[:, :3].abs().sum() > 0


def test_bad_noise_parameters_are_refused():
    with pytest.raises(ValueError, match="octaves"):
        PerlinNoiseConfig(octaves=0)


def test_controller_policy_runs_in_a_torchrl_rollout():
    env = make_env("reskill/FetchBlockSkills-v0", seed=0)
    rollout = env.rollout(50, ControllerPolicy(PushController(), PerlinNoiseConfig(), seed=0))
    assert rollout["action"].shape == (rollout.shape[0], 4)
    assert rollout["action"].abs().max() <= 1.0
    assert rollout["next", "is_success"].any()
