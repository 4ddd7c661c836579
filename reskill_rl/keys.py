"""TensorDict keys shared between the package's rooms.

Each key is named once here; shapes are given for one env (leading batch dims omitted).
"""

STATE = "state"
"""Flat policy state, float32 ``[S]``: ``observation`` followed by ``desired_goal``
(see :mod:`reskill_rl.envs.layout`)."""

OBSERVATION = "observation"
"""Robot and object state, float32 ``[O]`` (19 for block tasks, 40 for hook tasks)."""

ACHIEVED_GOAL = "achieved_goal"
"""Position of the object the task is about, float32 ``[3]`` (m, world frame)."""

DESIRED_GOAL = "desired_goal"
"""Where that object should be, float32 ``[3]`` (m, world frame)."""

SUCCESS = "is_success"
"""Whether the task's success test holds on this step, bool ``[1]``; equals ``reward == 1``."""

UNSTABLE = "sim_unstable"
"""Whether the simulator blew up on this step (MuJoCo's bad-state warnings, or a non-finite or huge
state), bool ``[1]``; the episode is then truncated and the step's observation is the last sane one
(:meth:`reskill_rl.envs.fetch_base.FetchTaskEnv.step`). In the skill env: whether the sub-env's
episode ended so inside the skill."""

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

PRIOR_LOG_DET = "prior_log_det"
"""``log|det dg/dz|`` of the skill prior's flow ``g = f(z, s)`` at a latent, float32 ``[]``."""

PRIOR_LOG_PROB = "prior_log_prob"
"""``log p(z | s)``, a latent's log-density under the skill prior, float32 ``[]`` (nats)."""


# The ReSkill agent (reskill_rl.agent). Outer (skill-level) keys, one row per skill:
HL_ACTION = "g"
"""The high-level action: a point of the skill prior's Gaussian base space, float32 ``[Z]``;
the skill is ``z = prior.inverse(g, s)`` at the skill's first state."""

HL_ACTION_LOG_PROB = "g_log_prob"
"""Log-probability of :data:`HL_ACTION` under the high-level policy when it was sampled, float32 ``[]``."""

SKILL_LEN = "skill_len"
"""Inner env steps the skill ran, float32 ``[1]``: ``H``, or fewer when the episode ended inside it.
GAE reads it as ``steps_to_next_obs`` (the high-level discount is ``gamma ** skill_len``)."""

INNER = "inner"
"""The skill's inner steps, a nested TensorDict of shape ``[H]`` (under ``"next"``); the keys below."""

# Inner-step keys (inside INNER, shape ``[H]`` per skill, one entry per env step):
DECODED_ACTION = "decoded_action"
"""The decoder's action ``a'_t = decoder(z, s_t)``, float32 ``[4]`` in ``[-1, 1]``."""

RESIDUAL = "residual"
"""The residual policy's unscaled correction ``delta_t``, float32 ``[4]``."""

RESIDUAL_LOG_PROB = "residual_log_prob"
"""Log-probability of :data:`RESIDUAL` when it was sampled, float32 ``[]``."""

RESIDUAL_WEIGHT = "residual_weight"
"""The residual gate's weight ``w`` when the step was taken, float32 ``[1]``."""

ACTION = "action"
"""The executed action ``clip(a'_t + w * delta_t, -1, 1)``, float32 ``[4]``."""

NEXT_STATE = "next_state"
"""The state after the inner step, float32 ``[S]``."""

NEXT_DECODED_ACTION = "next_decoded_action"
"""``decoder(z, s_{t+1})`` with the same ``z``: the residual critic's bootstrap input, float32 ``[4]``."""

VALID = "valid"
"""Whether the inner step was taken, bool ``[1]`` (False after the episode ended inside the skill)."""


# HAC (reskill_rl.agent.hac, reskill_rl.recipes.hac), one entry per env step of a collected rollout:
SUBGOAL = "subgoal"
"""The high level's subgoal the low level pursues on this step: a point of the goal space (the
object's position), float32 ``[G]`` (m, world frame)."""

SUBGOAL_ACTION = "subgoal_action"
"""The same subgoal as the high level's action, float32 ``[G]`` in ``[-1, 1]`` (its box, scaled)."""

NEW_SUBGOAL = "new_subgoal"
"""Whether the high level proposed :data:`SUBGOAL` on this step (a segment of the low level starts), bool ``[1]``."""

SUBGOAL_TEST = "subgoal_test"
"""Whether this step's subgoal is being tested (the low level acts without exploration noise), bool ``[1]``."""
