"""Running a scripted controller for one episode on a gymnasium task, and seeding it."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from reskill_rl import keys
from reskill_rl.controllers import Controller
from reskill_rl.controllers.noise import PerlinNoise, PerlinNoiseConfig


@dataclass
class Episode:
    """One trajectory. ``states[t]`` is observed before ``actions[t]`` is executed.

    Attributes:
        states: float32 ``[T, S]``, the flat state (observation + desired_goal).
        actions: float32 ``[T, 4]``, what the env executed (clipped to ``[-1, 1]``).
        raw_actions: float32 ``[T, 4]``, the controller's output plus noise, before clipping.
        success: whether ``info["is_success"]`` held at the last step.
        reset_seed: the seed the env was reset with; replaying ``actions`` from it repeats the
            trajectory exactly.
        unstable: the simulator blew up at the last step (``info["sim_unstable"]``); such an
            episode is cut there and never stored.
    """

    states: np.ndarray
    actions: np.ndarray
    raw_actions: np.ndarray
    success: bool
    reset_seed: int
    unstable: bool = False

    def __len__(self) -> int:
        return len(self.states)


def episode_rng(seed: int, episode: int) -> np.random.Generator:
    """The generator of episode ``episode`` of a run seeded ``seed``: independent of how the
    episodes are split among workers, so the same seed gives the same data."""
    return np.random.default_rng(np.random.SeedSequence([seed, episode]))


def flat_state(obs: dict) -> np.ndarray:
    """The flat state ``[S]`` of a gymnasium observation dict: ``observation`` then ``desired_goal``."""
    return np.concatenate([obs["observation"], obs["desired_goal"]])


def run_episode(
    env: gym.Env,
    controller: Controller,
    reset_seed: int,
    noise: PerlinNoise | None,
    stop_on_success: bool,
) -> Episode:
    """Reset ``env`` with ``reset_seed`` and run ``controller``, its position actions perturbed by
    ``noise``, until the time limit or, with ``stop_on_success``, until the first step where the
    task succeeds (that step kept)."""
    horizon = env.spec.max_episode_steps
    obs, _ = env.reset(seed=reset_seed)
    perturbation = noise.values if noise is not None else np.zeros((horizon, 3))
    if len(perturbation) < horizon:
        raise ValueError(f"the noise covers {len(perturbation)} steps, the episode may last {horizon}")
    states, raw = [], []
    success = unstable = False
    for t in range(horizon):
        state = flat_state(obs)
        action = controller(state)
        action[:3] += perturbation[t]
        states.append(state)
        raw.append(action)
        obs, _, terminated, truncated, info = env.step(np.clip(action, -1.0, 1.0))
        success = bool(info["is_success"])
        unstable = bool(info.get(keys.UNSTABLE, False))
        if unstable or terminated or truncated or (stop_on_success and success):
            break
    raw_actions = np.asarray(raw, dtype=np.float32)
    return Episode(
        states=np.asarray(states, dtype=np.float32),
        actions=np.clip(raw_actions, -1.0, 1.0),
        raw_actions=raw_actions,
        success=success,
        reset_seed=reset_seed,
        unstable=unstable,
    )


def seeded_episode(
    env: gym.Env,
    controller: Controller,
    rng: np.random.Generator,
    noise: PerlinNoiseConfig | None,
    stop_on_success: bool,
) -> Episode:
    """:func:`run_episode` with the reset seed, then the noise, drawn from ``rng``."""
    reset_seed = int(rng.integers(2**31))
    sequence = PerlinNoise(env.spec.max_episode_steps, rng, noise) if noise is not None else None
    return run_episode(env, controller, reset_seed, sequence, stop_on_success)
