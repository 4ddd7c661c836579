"""What the flat agents (PPO, SAC on raw actions) share: their config, env, state normaliser and evaluation.

A flat agent acts every env step on the task's TorchRL env
(:func:`reskill_rl.envs.torchrl_env.make_env`: ``state`` ``[S]`` in, ``action`` ``[4]`` in
``[-1, 1]`` out, sparse reward, ``is_success``), ``num_envs`` of them batched in one TorchRL
env (``make_env(num_envs=...)``). Its networks read states through a :class:`~reskill_rl.modules.StateNormalizer`
fitted on ``normalizer_steps`` random-action steps before training (as TorchRL's
``ObservationNorm.init_stats``; these steps are not counted in ``env_steps``), saved with the agent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType

from reskill_rl import keys
from reskill_rl.envs.torchrl_env import make_env
from reskill_rl.modules import StateNormalizer
from reskill_rl.training.config import RecipeConfig
from reskill_rl.training.evaluation import Evaluator, eval_batch_size, evaluate_episodes


@dataclass
class FlatConfig(RecipeConfig):
    """A flat recipe's settings: :class:`~reskill_rl.training.config.RecipeConfig`'s and

    Attributes:
        normalizer_steps: random-action env steps whose states fit the normaliser.
    """

    normalizer_steps: int = 2_000

    def __post_init__(self):
        super().__post_init__()
        if not isinstance(self.normalizer_steps, int) or self.normalizer_steps < 2:
            raise ValueError(f"normalizer_steps must be an integer >= 2, got {self.normalizer_steps!r}")


def make_flat_env(config: FlatConfig, seed: int, num_envs: int, device: torch.device | None = None) -> EnvBase:
    """``num_envs`` task envs batched in one TorchRL env (batch ``[num_envs]``), sub-env ``i``
    seeded ``seed + i``; its tensors on ``device`` (a learner's, the simulator staying on the CPU;
    ``None`` or the CPU: left where numpy makes them, :func:`~reskill_rl.envs.make_env`)."""
    on = None if device is None or torch.device(device).type == "cpu" else device
    return make_env(config.env_id, seed=seed, num_envs=num_envs, device=on, **config.env)


@torch.no_grad()
def fit_normalizer(normalizer: StateNormalizer, env: EnvBase, steps: int) -> StateNormalizer:
    """Fit ``normalizer`` on the states of (at least) ``steps`` uniformly random actions in ``env``."""
    rollout = env.rollout(max(2, math.ceil(steps / env.batch_size.numel())), break_when_any_done=False)
    return normalizer.fit(rollout.get(keys.STATE))


def flat_dims(config: FlatConfig) -> tuple[int, int]:
    """``(state_dim, action_dim)`` of the task's TorchRL env, read from a one-env instance's specs."""
    env = make_flat_env(config, 0, 1)
    try:
        return env.observation_spec[keys.STATE].shape[-1], env.action_spec.shape[-1]
    finally:
        env.close()


def flat_evaluator(config: FlatConfig, policy: TensorDictModuleBase) -> Evaluator:
    """The :data:`~reskill_rl.training.evaluation.Evaluator` of a flat recipe's trained ``policy``: its
    episodes in the task env, ``config.num_envs`` at most at once, as its training evaluated them."""

    def evaluate(episodes: int, seed: int, exploration: ExplorationType) -> dict[str, float]:
        env = make_flat_env(config, seed, eval_batch_size(episodes, config.num_envs))
        try:
            return evaluate_episodes(env, policy, episodes, seed, config.episode_steps, exploration)
        finally:
            env.close()

    return evaluate
