"""How good the scripted controllers are on their collection env and on each downstream task.

The evidence behind appendix E.1: the controllers should succeed on the empty collection table
and fall short downstream. An episode here runs to its time limit and succeeds when the task's
success test holds at its last step (the object is at its goal and stays there), the measure
the RL evaluation uses too. On the kitchen task each sub-task controller runs from the task's start
state and succeeds when its sub-task is done at the last step (:func:`kitchen_report`).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context

import gymnasium as gym
import numpy as np

from reskill_rl import keys
from reskill_rl.controllers.block import PickPlaceController
from reskill_rl.controllers.noise import PerlinNoiseConfig

_BLOCK_ENVS = (
    "reskill/FetchBlockSkills-v0",
    "reskill/SlipperyPush-v0",
    "reskill/TableCleanup-v0",
    "reskill/PyramidStack-v0",
)
REPORT_PAIRS: dict[str, tuple[str, ...]] = {
    "push": _BLOCK_ENVS,
    "pick_place": _BLOCK_ENVS,
    "pick_place_reference": _BLOCK_ENVS,
    "hook": ("reskill/FetchHookSkills-v0", "reskill/ComplexHook-v0"),
}
"""Controller label -> its collection env first, then the downstream tasks it is meant for."""

VARIANTS: dict[str, tuple[str, dict]] = {"pick_place_reference": ("pick_place", PickPlaceController.REFERENCE_SETTINGS)}
"""Labels that are a controller with settings: label -> (controller name, its settings)."""

KITCHEN_ENV = "reskill/FrankaKitchen-v0"
"""The kitchen task: its report has one row per sub-task controller, from the task's start state."""
KITCHEN_SUCCESS = "sub-task done at the episode's last step"
"""What success means in the kitchen report's table (:func:`format_report`'s footnote)."""


@dataclass(frozen=True)
class ReportRow:
    """One row of ``reskill controllers``: a controller's success rate on one env, clean and with
    noise, over ``episodes`` episodes."""

    controller: str
    env_id: str
    success_clean: float
    success_noisy: float
    episodes: int


def success_rate(controller: str, env_id: str, episodes: int, seed: int, noise: PerlinNoiseConfig | None) -> float:
    """Share of ``episodes`` seeded episodes whose last step is a success; ``controller`` is a
    label of :data:`REPORT_PAIRS`."""
    import gymnasium as gym

    import reskill_rl  # noqa: F401  (registers the ids in a fresh worker)
    from reskill_rl.controllers import make_controller
    from reskill_rl.data.episodes import episode_rng, seeded_episode

    env = gym.make(env_id)
    name, settings = VARIANTS.get(controller, (controller, {}))
    policy = make_controller(name, **settings)
    wins = [
        seeded_episode(env, policy, episode_rng(seed, e), noise, stop_on_success=False).success for e in range(episodes)
    ]
    env.close()
    return float(np.mean(wins))


def controller_report(
    episodes: int = 50, seed: int = 0, workers: int = 1, noise: PerlinNoiseConfig = PerlinNoiseConfig()
) -> list[ReportRow]:
    """Success rates, clean and with ``noise``, of every controller on every env of :data:`REPORT_PAIRS`."""
    jobs = [(c, e, n) for c, envs in REPORT_PAIRS.items() for e in envs for n in (None, noise)]
    args = [(c, e, episodes, seed, n) for c, e, n in jobs]
    if workers <= 1:
        rates = [success_rate(*a) for a in args]
    else:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            rates = list(pool.map(success_rate, *zip(*args, strict=True)))
    by_job = dict(zip(jobs, rates, strict=True))
    return [
        ReportRow(c, e, by_job[(c, e, None)], by_job[(c, e, noise)], episodes)
        for c, envs in REPORT_PAIRS.items()
        for e in envs
    ]


class SubTaskSuccess(gym.Wrapper):
    """The kitchen task with ``info["is_success"]`` saying whether one sub-task is done
    (:func:`~reskill_rl.controllers.kitchen.sub_task_done` on the new state), so
    :func:`~reskill_rl.data.episodes.seeded_episode` scores a sub-task controller as it scores a
    Fetch one; the task's own success needs all four of its sub-tasks."""

    def __init__(self, env: gym.Env, task: str):
        super().__init__(env)
        self.task = task

    def step(self, action):
        from reskill_rl.controllers.kitchen import sub_task_done

        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, keys.SUCCESS: sub_task_done(obs["observation"], self.task)}


def kitchen_success_rate(controller: str, episodes: int, seed: int, noise: PerlinNoiseConfig | None) -> float:
    """Share of ``episodes`` seeded episodes of the kitchen task, from its start state, at whose last
    step the sub-task of kitchen controller ``controller`` is done."""
    import reskill_rl  # noqa: F401  (registers the ids in a fresh worker)
    from reskill_rl.controllers import make_controller
    from reskill_rl.data.episodes import episode_rng, seeded_episode

    policy = make_controller(controller)
    env = SubTaskSuccess(gym.make(KITCHEN_ENV), policy.task)
    wins = [
        seeded_episode(env, policy, episode_rng(seed, e), noise, stop_on_success=False).success for e in range(episodes)
    ]
    env.close()
    return float(np.mean(wins))


def kitchen_report(
    episodes: int = 20, seed: int = 0, workers: int = 1, noise: PerlinNoiseConfig = PerlinNoiseConfig()
) -> list[ReportRow]:
    """Success rates, clean and with ``noise``, of every kitchen sub-task controller
    (:data:`~reskill_rl.controllers.kitchen.KITCHEN_CONTROLLERS`) on :data:`KITCHEN_ENV`."""
    from reskill_rl.controllers.kitchen import KITCHEN_CONTROLLERS

    jobs = [(c, n) for c in KITCHEN_CONTROLLERS for n in (None, noise)]
    args = [(c, episodes, seed, n) for c, n in jobs]
    if workers <= 1:
        rates = [kitchen_success_rate(*a) for a in args]
    else:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            rates = list(pool.map(kitchen_success_rate, *zip(*args, strict=True)))
    by_job = dict(zip(jobs, rates, strict=True))
    return [ReportRow(c, KITCHEN_ENV, by_job[(c, None)], by_job[(c, noise)], episodes) for c in KITCHEN_CONTROLLERS]


def format_report(rows: list[ReportRow], success: str = "task solved at the episode's last step") -> str:
    """The report as a fixed-width table, its footnote saying what ``success`` is."""
    lines = [f"{'controller':20s} {'env':30s} {'clean':>7s} {'noisy':>7s}", "-" * 67]
    for row in rows:
        lines.append(f"{row.controller:20s} {row.env_id:30s} {row.success_clean:7.0%} {row.success_noisy:7.0%}")
    lines.append(f"({rows[0].episodes} seeded episodes per cell; success = {success})")
    return "\n".join(lines)
