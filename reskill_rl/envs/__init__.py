"""Task environments: gymnasium envs on the Fetch robot, and ``make_env`` for TorchRL.

Importing :mod:`reskill_rl` registers these gymnasium ids (see ``reskill envs``):

- ``reskill/FetchBlockSkills-v0``, ``reskill/FetchHookSkills-v0``: data-collection scenes;
- ``reskill/SlipperyPush-v0``, ``reskill/TableCleanup-v0``, ``reskill/PyramidStack-v0``,
  ``reskill/ComplexHook-v0``: the downstream tasks of the paper;
- ``reskill/FrankaKitchen-v0``: Franka Kitchen's four sub-tasks in order (appendix D, :mod:`reskill_rl.envs.kitchen`).

:data:`~reskill_rl.envs.registration.TASKS` is the one table of them: name, id, env class, horizon, skill family.
"""

from reskill_rl.envs.layout import BLOCK_LAYOUT, HOOK_LAYOUT, KITCHEN_LAYOUT, StateLayout
from reskill_rl.envs.registration import (
    TASKS,
    Task,
    env_class,
    figure5_task_names,
    register_envs,
    register_task,
    task_named,
    task_names,
)
from reskill_rl.envs.torchrl_env import make_env

__all__ = [
    "BLOCK_LAYOUT",
    "HOOK_LAYOUT",
    "KITCHEN_LAYOUT",
    "StateLayout",
    "TASKS",
    "Task",
    "env_class",
    "figure5_task_names",
    "register_envs",
    "register_task",
    "task_named",
    "task_names",
    "make_env",
]
