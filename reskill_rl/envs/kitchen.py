"""Franka Kitchen (appendix D): gymnasium-robotics' ``FrankaKitchen-v1`` with the sub-task sequence of
the paper's comparison with SPiRL, registered as ``reskill/FrankaKitchen-v0``.

The downstream task is SPiRL's kitchen target (D4RL's ``kitchen-mixed``): open the microwave, move
the kettle, turn on the bottom burner, turn on the light switch, in that order
(:data:`KITCHEN_TASKS`). The order is enforced as in the D4RL version SPiRL trains on
(``ENFORCE_TASK_ORDER``): after a step, the sub-tasks not yet credited are walked in order and each
one within ``BONUS_THRESH`` (0.3, gymnasium-robotics' own threshold) of its goal is credited while
every one before it in that walk is too; each credit is reward 1, once. So a kettle moved before
the microwave is opened earns nothing until the microwave opens, and then both are credited in
that step. Success (``info["is_success"]``) is all four credited; the episode terminates then,
and is truncated at 280 steps (``TASKS``), FrankaKitchen-v1's own length.

Why a layer over ``KitchenEnv`` rather than ``gymnasium.make("FrankaKitchen-v1", ...)`` as is:
v1 credits completed sub-tasks in any order and returns its goals as nested dicts; this layer keeps
its simulator, observation noise and goal test, and adds the order, the success flag and this
project's observation dict (``observation [59]``, an empty ``desired_goal [0]``), so
``make_env``, :class:`~reskill_rl.agent.skill_env.SkillEnv` and the recipes take it unchanged.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import BONUS_THRESH, KitchenEnv

from reskill_rl import keys
from reskill_rl.envs.layout import KITCHEN_LAYOUT, StateLayout

KITCHEN_TASKS = ("microwave", "kettle", "bottom burner", "light switch")
"""The downstream sub-task sequence (SPiRL's kitchen target, D4RL's ``kitchen-mixed`` elements)."""


class FrankaKitchenEnv(gym.Env):
    """The four sub-tasks of :data:`KITCHEN_TASKS` in order, on FrankaKitchen-v1's scene and robot.

    Observation: ``observation`` float64 ``[59]`` (FrankaKitchen-v1's: robot joint positions and
    velocities, object positions and velocities, :data:`~reskill_rl.envs.layout.KITCHEN_LAYOUT`)
    and ``desired_goal`` ``[0]`` (the sequence is fixed, so the state carries no goal). Action:
    9 joint velocities in ``[-1, 1]``. Reward: the number of sub-tasks credited in the step (module
    docstring). Info: ``is_success`` (bool), ``tasks_completed`` (int, credited so far).

    Keyword arguments go to gymnasium-robotics' ``KitchenEnv`` (``render_mode``, ``width``,
    ``height``, ``robot_noise_ratio``, ``object_noise_ratio``).
    """

    layout: ClassVar[StateLayout] = KITCHEN_LAYOUT
    params: ClassVar[dict] = {}
    summary: ClassVar[str] = "Franka Kitchen: microwave, kettle, bottom burner, light switch in order; 1 per sub-task"
    metadata = KitchenEnv.metadata

    def __init__(self, **kwargs: Any) -> None:
        self.kitchen = KitchenEnv(
            tasks_to_complete=list(KITCHEN_TASKS),
            terminate_on_tasks_completed=False,
            remove_task_when_completed=False,
            **kwargs,
        )
        self.render_mode = self.kitchen.render_mode
        self.action_space = self.kitchen.action_space
        self.observation_space = spaces.Dict(
            {
                keys.OBSERVATION: self.kitchen.observation_space[keys.OBSERVATION],
                keys.DESIRED_GOAL: spaces.Box(-np.inf, np.inf, shape=(0,), dtype=np.float64),
            }
        )
        self.completed = 0
        """Sub-tasks of :data:`KITCHEN_TASKS` credited so far this episode."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, _ = self.kitchen.reset(seed=seed)
        self.completed = 0
        return self._obs(obs), self._info()

    def step(self, action):
        obs, _, _, truncated, _ = self.kitchen.step(action)
        before = self.completed
        while self.completed < len(KITCHEN_TASKS) and _done(obs, KITCHEN_TASKS[self.completed]):
            self.completed += 1
        success = self.completed == len(KITCHEN_TASKS)
        return self._obs(obs), float(self.completed - before), success, truncated, self._info()

    def render(self):
        return self.kitchen.render()

    def close(self):
        self.kitchen.close()

    def _info(self) -> dict[str, Any]:
        return {keys.SUCCESS: self.completed == len(KITCHEN_TASKS), "tasks_completed": self.completed}

    @staticmethod
    def _obs(obs: dict) -> dict[str, np.ndarray]:
        return {keys.OBSERVATION: obs[keys.OBSERVATION], keys.DESIRED_GOAL: np.zeros(0)}


def _done(obs: dict, task: str) -> bool:
    """Whether ``task``'s joints are within ``BONUS_THRESH`` of its goal (FrankaKitchen-v1's test)."""
    return bool(np.linalg.norm(obs["achieved_goal"][task] - obs["desired_goal"][task]) < BONUS_THRESH)
