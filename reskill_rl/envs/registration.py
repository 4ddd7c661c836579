"""Registers the reskill tasks in gymnasium under the ``reskill`` namespace.

This module imports only gymnasium, so that ``import reskill_rl`` registers the ids cheaply;
MuJoCo and the env classes load when an env is made.
"""

from __future__ import annotations

import gymnasium as gym

TASKS: dict[str, tuple[str, int]] = {
    "reskill/FetchBlockSkills-v0": ("FetchBlockSkillsEnv", 50),
    "reskill/FetchHookSkills-v0": ("FetchHookSkillsEnv", 100),
    "reskill/SlipperyPush-v0": ("SlipperyPushEnv", 100),
    "reskill/TableCleanup-v0": ("TableCleanupEnv", 50),
    "reskill/PyramidStack-v0": ("PyramidStackEnv", 50),
    "reskill/ComplexHook-v0": ("ComplexHookEnv", 100),
    "reskill/FrankaKitchen-v0": ("reskill_rl.envs.kitchen:FrankaKitchenEnv", 280),
}
"""Env id -> (class name in :mod:`reskill_rl.envs.tasks`, or ``module:Class`` for an env defined
elsewhere; episode length of the paper)."""

DOWNSTREAM_TASKS = (
    "reskill/SlipperyPush-v0",
    "reskill/TableCleanup-v0",
    "reskill/PyramidStack-v0",
    "reskill/ComplexHook-v0",
    "reskill/FrankaKitchen-v0",
)


def register_envs() -> None:
    """Register every id of :data:`TASKS` (idempotent)."""
    for env_id, (class_name, horizon) in TASKS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=_entry_point(class_name), max_episode_steps=horizon)


def _entry_point(class_name: str) -> str:
    return class_name if ":" in class_name else f"reskill_rl.envs.tasks:{class_name}"


def env_class(env_id: str) -> type:
    """The env class registered as ``env_id``; ``ValueError`` listing the known ids otherwise."""
    if env_id not in TASKS:
        raise ValueError(f"unknown env id {env_id!r}; known ids: {', '.join(TASKS)}")
    import importlib

    module, name = _entry_point(TASKS[env_id][0]).split(":")
    return getattr(importlib.import_module(module), name)
