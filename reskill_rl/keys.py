"""TensorDict keys shared between the package's rooms.

Each key is named once here; shapes are given for one env (leading batch dims omitted).
"""

STATE = "state"
"""Flat policy state, float32 ``[S]``: ``observation`` followed by ``desired_goal`` (see :mod:`reskill_rl.envs.layout`)."""

OBSERVATION = "observation"
"""Robot and object state, float32 ``[O]`` (19 for block tasks, 40 for hook tasks)."""

ACHIEVED_GOAL = "achieved_goal"
"""Position of the object the task is about, float32 ``[3]`` (m, world frame)."""

DESIRED_GOAL = "desired_goal"
"""Where that object should be, float32 ``[3]`` (m, world frame)."""

SUCCESS = "is_success"
"""Whether the task's success test holds on this step, bool ``[1]``; equals ``reward == 1``."""

STEP_COUNT = "step_count"
"""Steps since the last reset, int64 ``[1]`` (TorchRL's :class:`~torchrl.envs.StepCounter`)."""

EPISODE_REWARD = "episode_reward"
"""Running sum of the episode's rewards, float32 ``[1]`` (TorchRL's :class:`~torchrl.envs.RewardSum`)."""

PIXELS = "pixels"
"""Rendered frame, uint8 ``[H, W, 3]``, only when the env is made with ``from_pixels=True``."""


# Skill windows (batch ``[B]``), read by the skill model and its loss, made by reskill_rl.data.
WINDOW_STATES = "states"
"""States of an H-step skill window, float32 ``[H, S]``."""

WINDOW_ACTIONS = "actions"
"""Actions the env executed in the window, float32 ``[H, 4]`` in ``[-1, 1]``."""

WINDOW_RAW_ACTIONS = "raw_actions"
"""The controller's actions before clipping, float32 ``[H, 4]``."""

Z_LOC = "z_loc"
"""Posterior mean of the skill latent, float32 ``[Z]``."""

Z_SCALE = "z_scale"
"""Posterior standard deviation of the skill latent, float32 ``[Z]``."""

SKILL_Z = "z"
"""A skill latent, float32 ``[Z]`` (a posterior sample when training)."""

DECODED_ACTIONS = "decoded_actions"
"""The decoder's actions for a window, float32 ``[H, 4]``."""
