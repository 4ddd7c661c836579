"""The task registry: one table of every reskill task, and its registration in gymnasium.

:data:`TASKS` is the one place a task is listed. Registration (the ``reskill/...`` gymnasium
ids), the task names of ``reskill train --task`` and their configs, the shipped skill model a
task defaults to, the order of tasks in results tables and figures, and the task list of
``recipes/reproduce_figure5.sh`` all read it. A task's default settings are its yamls,
``recipes/configs/<algo>/<name>.yaml``, found by the task's name.

This module imports only gymnasium, so that ``import reskill_rl`` registers the ids cheaply;
MuJoCo and the env classes load when an env is made. Skill families and models are names here
(strings); :mod:`reskill_rl.shipped` resolves them.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

import gymnasium as gym

from reskill_rl.envs.params import HORIZON, resolve


@dataclass(frozen=True)
class Task:
    """One row of the task table.

    Attributes:
        name: the task's name in ``reskill train --task``, configs (``<name>.yaml``) and results
            folders; ``None`` for a data-collection scene, which is not trained on.
        env_id: its gymnasium id, ``reskill/...``.
        entry_point: the env class: a class name in :mod:`reskill_rl.envs.tasks`, ``module:Class``
            for one defined elsewhere, or the class itself.
        horizon: episode length in env steps (the paper's), the time limit of the registered id.
        family: the skill family whose state layout the task shares (``"block"``, ``"hook"``,
            ``"kitchen"``): the skill models and behaviour priors it can use.
        skills: the shipped skill model used when a run names none; ``None``: none is shipped
            for the family (``reskill train`` then needs ``--skills``).
        figure5: one of the paper's Figure 5 tasks: ``recipes/reproduce_figure5.sh`` sweeps it,
            and results tables and figures list these first, in table order.
    """

    name: str | None
    env_id: str
    entry_point: str | type
    horizon: int
    family: str
    skills: str | None
    figure5: bool = False


TASKS: dict[str, Task] = {
    task.env_id: task
    for task in (
        Task(None, "reskill/FetchBlockSkills-v0", "FetchBlockSkillsEnv", 50, "block", "block"),
        Task(None, "reskill/FetchHookSkills-v0", "FetchHookSkillsEnv", 100, "hook", "hook"),
        Task("slippery_push", "reskill/SlipperyPush-v0", "SlipperyPushEnv", 100, "block", "block", figure5=True),
        Task("table_cleanup", "reskill/TableCleanup-v0", "TableCleanupEnv", 50, "block", "block", figure5=True),
        Task("pyramid_stack", "reskill/PyramidStack-v0", "PyramidStackEnv", 50, "block", "block", figure5=True),
        Task("complex_hook", "reskill/ComplexHook-v0", "ComplexHookEnv", 100, "hook", "hook", figure5=True),
        Task(
            "kitchen", "reskill/FrankaKitchen-v0", "reskill_rl.envs.kitchen:FrankaKitchenEnv", 280, "kitchen", "kitchen"
        ),
    )
}
"""Env id -> :class:`Task`, in table order (the order of ``reskill envs`` and of results)."""


def task_names() -> list[str]:
    """The names ``reskill train --task`` takes, in table order."""
    return [task.name for task in TASKS.values() if task.name is not None]


def figure5_task_names() -> list[str]:
    """The names of the Figure 5 tasks, in table order: the sweep's tasks and the results' order."""
    return [task.name for task in TASKS.values() if task.figure5 and task.name is not None]


def task_named(name: str) -> Task:
    """The task ``reskill train --task name`` trains on; ``ValueError`` listing the names otherwise."""
    for task in TASKS.values():
        if name is not None and task.name == name:
            return task
    raise ValueError(f"unknown task {name!r}; tasks: {', '.join(task_names())}")


def register_task(task: Task) -> None:
    """Add ``task`` to :data:`TASKS` and register its gymnasium id, in this process.

    A task every ``reskill`` command and worker process sees belongs in the table above instead;
    this is for a task defined in a script or a test. ``ValueError`` if its id or name is taken.
    """
    if task.env_id in TASKS:
        raise ValueError(f"the env id {task.env_id!r} is already registered")
    if task.name is not None and task.name in task_names():
        raise ValueError(f"the task name {task.name!r} is already registered")
    if task.horizon < 1:
        raise ValueError(f"a task's horizon must be >= 1, got {task.horizon}")
    TASKS[task.env_id] = task
    register_envs()


def register_envs() -> None:
    """Register every id of :data:`TASKS` in gymnasium (idempotent)."""
    for task in TASKS.values():
        if task.env_id not in gym.registry:
            gym.register(id=task.env_id, entry_point=_entry_point(task), max_episode_steps=task.horizon)


def _entry_point(task: Task) -> str | type:
    point = task.entry_point
    return point if not isinstance(point, str) or ":" in point else f"reskill_rl.envs.tasks:{point}"


def env_class(env_id: str) -> type:
    """The env class registered as ``env_id``; ``ValueError`` listing the known ids otherwise."""
    if env_id not in TASKS:
        raise ValueError(f"unknown env id {env_id!r}; known ids: {', '.join(TASKS)}")
    point = _entry_point(TASKS[env_id])
    if not isinstance(point, str):
        return point
    module, name = point.split(":")
    return getattr(importlib.import_module(module), name)


def check_env_overrides(env_id: str, env: dict) -> None:
    """Check a run's task overrides ``env`` of ``env_id`` (known names, valid values, and the
    ``horizon``) before anything is written; ``ValueError``/``TypeError`` naming the bad one."""
    env = dict(env)
    horizon = env.pop("horizon", None)
    if horizon is not None:
        HORIZON.validate("horizon", horizon)
    resolve(env_class(env_id).params, env, env_id)
