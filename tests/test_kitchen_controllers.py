"""Franka Kitchen's scripted controllers: each sub-task from the task's start state, clean and noisy,
and the demonstrations that run them in drawn orders."""

from __future__ import annotations

from collections import Counter

import gymnasium as gym
import numpy as np
import pytest
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import BONUS_THRESH, OBS_ELEMENT_GOALS, OBS_ELEMENT_INDICES

import reskill_rl  # noqa: F401
from reskill_rl.analysis.controller_report import (
    KITCHEN_ENV,
    KITCHEN_SUCCESS,
    ReportRow,
    format_report,
    kitchen_success_rate,
)
from reskill_rl.cli import main
from reskill_rl.controllers import CONTROLLERS, PerlinNoiseConfig, make_controller
from reskill_rl.controllers.kitchen import (
    BLOCKS,
    KITCHEN_CONTROLLERS,
    contains_run,
    draw_order,
    feasible,
    sub_task_distance,
    sub_task_done,
)
from reskill_rl.data.collect import CollectConfig, collect, for_episode
from reskill_rl.data.dataset import load_steps
from reskill_rl.data.episodes import episode_rng, seeded_episode
from reskill_rl.envs.kitchen import KITCHEN_TASKS


@pytest.fixture(scope="module")
def env():
    env = gym.make(KITCHEN_ENV)
    yield env
    env.close()


def simulated_distance(env: gym.Env, task: str) -> float:
    """Distance of ``task``'s joints from their goal in the simulator itself (the env's own test)."""
    qpos = env.unwrapped.kitchen.data.qpos
    return float(np.linalg.norm(qpos[OBS_ELEMENT_INDICES[task]] - OBS_ELEMENT_GOALS[task]))


def test_the_seven_sub_task_controllers_are_registered_by_name():
    assert set(KITCHEN_CONTROLLERS) == {
        "microwave",
        "kettle",
        "bottom_burner",
        "top_burner",
        "light_switch",
        "slide_cabinet",
        "hinge_cabinet",
    }
    assert all(CONTROLLERS[name] is cls for name, cls in KITCHEN_CONTROLLERS.items())
    assert {cls.task for cls in KITCHEN_CONTROLLERS.values()} == set(OBS_ELEMENT_GOALS)


@pytest.mark.parametrize("name", list(KITCHEN_CONTROLLERS))
def test_each_clean_controller_completes_its_sub_task_from_the_start_state(env, name):
    controller = make_controller(name)
    episode = seeded_episode(env, controller, episode_rng(0, 0), None, stop_on_success=False)
    assert len(episode) == env.spec.max_episode_steps  # a sub-task alone never ends the episode
    assert episode.actions.shape == (len(episode), 9) and np.abs(episode.actions).max() <= 1.0
    assert sub_task_distance(episode.states[0], controller.task) >= BONUS_THRESH  # not done at the start ...
    assert simulated_distance(env, controller.task) < BONUS_THRESH  # ... done, and still done, at the last step


def test_the_noisy_controller_differs_from_the_clean_one(env):
    controller = make_controller("microwave")
    clean = seeded_episode(env, controller, episode_rng(0, 1), None, stop_on_success=False)
    noisy = seeded_episode(env, controller, episode_rng(0, 1), PerlinNoiseConfig(), stop_on_success=False)
    assert noisy.reset_seed == clean.reset_seed  # the same start, only the noise differs
    assert np.abs(noisy.actions - clean.actions).max() > 0.05
    assert np.abs(noisy.states[:, :7] - clean.states[:, :7]).max() > 0.01  # the arm's path differs (rad)


def test_the_report_scores_a_sub_task_at_the_last_step():
    assert kitchen_success_rate("light_switch", episodes=1, seed=0, noise=None) == 1.0
    table = format_report([ReportRow("light_switch", KITCHEN_ENV, 1.0, 0.5, 1)], KITCHEN_SUCCESS)
    assert "light_switch" in table and "100%" in table and KITCHEN_SUCCESS in table


def test_reskill_controllers_takes_only_the_kitchen_as_env(capsys):
    assert main(["controllers", "--env", "reskill/FetchPush-v0", "--episodes", "1"]) == 2
    assert "--env takes reskill/FrankaKitchen-v0" in capsys.readouterr().err


def test_drawn_orders_never_hold_the_target_sequence_as_a_run():
    rng = np.random.default_rng(0)
    orders = [draw_order(rng) for _ in range(2000)]
    assert not any(contains_run(order, KITCHEN_TASKS) for order in orders)
    assert all(len(set(order)) == len(order) and set(order) <= set(OBS_ELEMENT_GOALS) for order in orders)
    assert all(feasible(order) for order in orders)  # nothing after what the open hinge door blocks ...
    left_out = [set(OBS_ELEMENT_GOALS) - set(order) for order in orders]
    assert all(not out or out <= set(BLOCKS["hinge cabinet"]) for out in left_out)  # ... and only that is left out
    firsts = Counter(order[0] for order in orders)
    assert set(firsts) == set(OBS_ELEMENT_GOALS) and min(firsts.values()) > 200  # each sub-task often first
    assert len(set(orders)) > 1000  # a wide variety
    assert contains_run(("top burner", *KITCHEN_TASKS, "kettle"), KITCHEN_TASKS)
    assert not contains_run(("microwave", "kettle", "light switch", "bottom burner"), KITCHEN_TASKS)


def test_an_episode_order_is_drawn_for_the_kitchen_only():
    rng = np.random.default_rng(1)
    before = rng.bit_generator.state
    push = make_controller("push")
    assert for_episode(push, rng) is push and rng.bit_generator.state == before  # Fetch data unchanged
    kitchen = make_controller("kitchen")
    assert for_episode(kitchen, rng).order == draw_order(np.random.default_rng(1))


def test_collected_kitchen_episodes_never_perform_the_target_sequence_as_a_run(tmp_path):
    config = CollectConfig(env_id=KITCHEN_ENV, controllers=("kitchen",), episodes=2, seed=0, shard_size=2)
    manifest = collect(config, tmp_path / "data", progress=False)
    assert manifest["action_dim"] == 9 and manifest["counts"]["kept"] == 2
    _, steps, trajectories = load_steps(tmp_path / "data")
    for start, length in zip(trajectories["start"].tolist(), trajectories["length"].tolist(), strict=True):
        states = steps["states"][start : start + length].numpy()
        first_done = {
            task: next(t for t, state in enumerate(states) if sub_task_done(state, task))
            for task in OBS_ELEMENT_GOALS
            if any(sub_task_done(state, task) for state in states)
        }
        performed = tuple(sorted(first_done, key=first_done.get))
        assert len(performed) >= 2  # the episode demonstrates several sub-tasks ...
        assert not contains_run(performed, KITCHEN_TASKS)  # ... never the target sequence whole
