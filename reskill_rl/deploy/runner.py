"""The skill clock around an exported policy, and seeded episodes on a gymnasium env.

A ReSkill policy is a two-level controller with a clock: where a skill starts (``step_in_skill``
0) the high level picks ``z`` from the state, and for ``H`` steps (the program's
``skill_length``, 10) the decoder and the residual make each action from ``z`` and the current
state. :class:`Controller` keeps that clock and ``z`` between calls; a skill also ends with its
episode (:meth:`Controller.reset`). :func:`evaluate` runs episodes as the run folder's evaluation
(``reskill evaluate RUN``) does, on the same seeds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import Tensor

from reskill_rl.deploy.program import PolicyProgram

StateFn = Callable[[Any], np.ndarray]
"""A gymnasium observation -> the policy's raw state, float32 ``[S]``."""


def flat_state(obs: Any) -> np.ndarray:
    """The state of a reskill task's observation, float32 ``[S]``: ``observation`` then
    ``desired_goal`` (the layout the skill models were trained on); an array observation as it is."""
    if isinstance(obs, dict):
        return np.concatenate([obs["observation"], obs["desired_goal"]]).astype(np.float32)
    return np.asarray(obs, dtype=np.float32).reshape(-1)


class Controller:
    """The skill clock, ``z`` and the noise for ``batch`` envs stepped together.

    Args:
        policy: a loaded program (:func:`~reskill_rl.deploy.program.load_policy`).
        batch: ``B``, envs per call.
        sample: draw the noise of a ``--stochastic`` program (from ``generator``) instead of
            feeding zeros, which makes it the deterministic policy. ``ValueError`` for a
            deterministic program.
        generator: the torch generator of the draws (default torch's global one).

    The residual's noise follows the run's ``residual_noise_correlation`` ``beta`` over a skill's
    steps (an AR(1) process restarted with each skill, as in training): ``eps_0 = xi_0``,
    ``eps_t = beta * eps_{t-1} + sqrt(1 - beta^2) * xi_t``. ``g_noise`` is drawn at every step and
    read where a skill starts.
    """

    def __init__(
        self, policy: PolicyProgram, batch: int = 1, sample: bool = False, generator: torch.Generator | None = None
    ) -> None:
        if sample and not policy.stochastic:
            raise ValueError(f"{policy.source} is a deterministic program: export it with --stochastic to sample")
        self.policy, self.batch, self.sample, self.generator = policy, int(batch), bool(sample), generator
        self.step_in_skill = torch.zeros(self.batch, dtype=torch.long)
        self.z = torch.zeros(self.batch, policy.z_dim)
        self._residual_noise = torch.zeros(self.batch, policy.action_dim)
        self._beta = torch.as_tensor(policy.metadata["residual_noise_correlation"], dtype=torch.float32)

    def reset(self, done: Tensor | np.ndarray | None = None) -> None:
        """Start a new skill at the next call in the envs where ``done`` (bool ``[B]``; all if ``None``):
        after an env's reset, as a skill ends with its episode."""
        if done is None:
            self.step_in_skill = torch.zeros_like(self.step_in_skill)
        else:
            self.step_in_skill = self.step_in_skill.masked_fill(torch.as_tensor(done).reshape(self.batch).bool(), 0)

    @torch.inference_mode()
    def act(self, state: Tensor | np.ndarray) -> Tensor:
        """The actions ``[B, A]`` (float32, in ``[-1, 1]``) for the raw states ``[B, S]``; advances the clock."""
        state = torch.as_tensor(state, dtype=torch.float32).reshape(self.batch, self.policy.state_dim)
        action, self.z = self.policy.act(state, self.step_in_skill, self.z, *self._noise())
        self.step_in_skill = (self.step_in_skill + 1) % self.policy.skill_length
        return action

    def _noise(self) -> tuple[Tensor, ...]:
        """The program's noise inputs: none, zeros, or this step's draws ``(g_noise [B, Z], residual_noise [B, A])``."""
        if not self.policy.stochastic:
            return ()
        shape_g, shape_a = (self.batch, self.policy.z_dim), (self.batch, self.policy.action_dim)
        if not self.sample:
            return torch.zeros(shape_g), torch.zeros(shape_a)
        g_noise = torch.randn(shape_g, generator=self.generator)
        fresh = torch.randn(shape_a, generator=self.generator)
        carried = self._beta * self._residual_noise + (1.0 - self._beta * self._beta).sqrt() * fresh
        self._residual_noise = torch.where((self.step_in_skill == 0).unsqueeze(-1), fresh, carried)
        return g_noise, self._residual_noise


def run_slot(
    env: gym.Env, controller: Controller, seed: int, skills: int, state_fn: StateFn = flat_state
) -> list[tuple[bool, float]]:
    """``skills`` skills on ``env`` from a reset seeded ``seed``, as one sub-env of the run folder's
    evaluation runs them: a skill ends after ``H`` steps or with its episode, after which the env is
    reset (unseeded) and the next skill starts a new episode. ``controller`` is of batch 1.

    Returns ``[(success, episode_return), ...]`` for each episode that ended within them (the first
    always does when ``skills * H`` covers the time limit): ``is_success`` at its last step, and
    its summed reward.
    """
    obs, _ = env.reset(seed=seed)
    controller.reset()
    ended, episode_return, skill = [], 0.0, 0
    while skill < skills:
        action = controller.act(state_fn(obs)[None])[0].numpy()
        obs, reward, terminated, truncated, info = env.step(action)
        episode_return += float(reward)
        if terminated or truncated:
            ended.append((bool(info.get("is_success", False)), episode_return))
            skill += 1
            if skill < skills:
                obs, _ = env.reset()
                controller.reset()
                episode_return = 0.0
        elif int(controller.step_in_skill[0]) == 0:
            skill += 1
    return ended


def evaluate(
    policy: PolicyProgram,
    env: gym.Env,
    episodes: int,
    seed: int,
    *,
    state_fn: StateFn = flat_state,
    sample: bool = False,
    generator: torch.Generator | None = None,
) -> dict[str, float]:
    """``policy`` on ``episodes`` episodes of ``env`` seeded ``seed + i``, as ``reskill evaluate
    RUN`` runs a run folder's (each episode gets ``ceil(T / H)`` skills, ``T`` the env's time
    limit; an episode that ends early is followed by another in its slot, counted in order, as
    there): success rate (``is_success`` at each episode's last step) and mean episode return.
    ``sample``/``generator``: as :class:`Controller`. ``env`` must have a time limit
    (``env.spec.max_episode_steps``); it is left open.

    Raises:
        ValueError: ``env``'s states or actions are not of the policy's sizes, or it has no time limit.
    """
    name = env.spec.id if env.spec is not None else type(env).__name__
    state = state_fn(env.observation_space.sample())
    policy.check_sizes(len(state), tuple(env.action_space.shape or ()), name)
    limit = env.spec.max_episode_steps if env.spec is not None else None
    if limit is None:
        raise ValueError(f"{name} has no time limit (max_episode_steps): evaluate runs episodes of a fixed length")
    skills = math.ceil(limit / policy.skill_length)
    controller = Controller(policy, 1, sample, generator)
    ended: list[tuple[bool, float]] = []
    slot = 0
    while len(ended) < episodes:
        ended += run_slot(env, controller, seed + slot, skills, state_fn)
        slot += 1
    success = [float(done) for done, _ in ended[:episodes]]
    returns = [episode_return for _, episode_return in ended[:episodes]]
    return {"success_rate": sum(success) / episodes, "episode_return": sum(returns) / episodes}
