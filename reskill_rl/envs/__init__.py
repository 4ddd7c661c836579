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


def __getattr__(name: str):
    """``make_env`` on first use: it brings torch and TorchRL (about 2 s of the package's import on
    an idle core), which ``import reskill_rl`` and the ``reskill`` command's parsing need not pay; a
    second writer on a run folder is refused before they load."""
    if name == "make_env":
        from reskill_rl.envs.torchrl_env import make_env

        return make_env
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
