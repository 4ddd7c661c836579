"""Flat PPO on raw actions: the paper's PPO baseline (Figure 5).

    python recipes/ppo.py --task slippery_push --out runs/ppo/slippery_push/seed0
    reskill train --algo ppo --task slippery_push --out runs/ppo/slippery_push/seed0   # the same

The composition, in the shape of TorchRL's ``sota-implementations/ppo``:

    env        the task's TorchRL env, num_envs batched (make_env(num_envs=N)): state [S] -> action [4], sparse reward
    modules    Gaussian actor (state-independent std, SpinningUp's) and critic MLPs over normalised states
    collector  Collector(env, actor, frames_per_batch) -> batch [num_envs, T] of env steps
    loss       GAE (gamma per env step) + ClipPPOLoss, minibatch epochs (reskill_rl.training.ppo)
    loop       per batch: GAE, PPO update; evaluate / log / checkpoint when due (reskill_rl.training.runs)

Settings: ``recipes/configs/ppo/default.yaml`` (:class:`PPORecipeConfig`).
"""

from __future__ import annotations

import functools
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.collectors import Collector
from torchrl.modules import ValueOperator

from reskill_rl import keys
from reskill_rl.agent.networks import GaussianHead, StateMLP, gaussian_actor
from reskill_rl.modules import StateNormalizer
from reskill_rl.training.config import PPOConfig, checked_dataclass
from reskill_rl.training.evaluation import EVAL_SEED_OFFSET, Evaluator, eval_batch_size, evaluate_episodes
from reskill_rl.training.flat import FlatConfig, fit_normalizer, flat_dims, flat_evaluator, make_flat_env
from reskill_rl.training.ppo import make_loss, make_optimizer, ppo_update
from reskill_rl.training.runs import RunFolder

ACTION_LOG_PROB = "action_log_prob"
"""Log-probability of the sampled ``action`` under the collecting policy, float32 ``[]``."""


@dataclass
class PPORecipeConfig(FlatConfig):
    """Flat PPO: :class:`~reskill_rl.training.flat.FlatConfig` plus

    Attributes:
        frames_per_batch: env steps per PPO update over all envs (SpinningUp: 4000); a multiple
            of ``num_envs``.
        ppo: the :class:`~reskill_rl.training.config.PPOConfig` (gamma per env step).
    """

    ALGO = "ppo"
    algo: str = "ppo"
    frames_per_batch: int = 4_000
    ppo: PPOConfig = field(default_factory=PPOConfig)

    def __post_init__(self):
        if isinstance(self.ppo, dict):
            self.ppo = checked_dataclass(PPOConfig, self.ppo, "ppo")
        super().__post_init__()
        if (
            not isinstance(self.frames_per_batch, int)
            or self.frames_per_batch < 1
            or self.frames_per_batch % self.num_envs
        ):
            raise ValueError(
                f"frames_per_batch ({self.frames_per_batch}) must be a positive multiple of num_envs ({self.num_envs})"
            )


Config = PPORecipeConfig
"""The recipe's config, by the name :mod:`reskill_rl.recipes` looks up."""


class PPOAgent(nn.Module):
    """The normaliser (fitted on random steps by :func:`train`), the actor (``state [S] -> action [A]``,
    ``action_log_prob``) and the critic (``state -> state_value [1]``), separate MLPs as SpinningUp's.
    ``policy`` is what the collector and the evaluation run (here the actor itself); ``action_key``
    and ``log_prob_key`` are what ``ClipPPOLoss`` reads. ``normalizer``: a fitted one to read
    states through (another recipe's), else a fresh one."""

    action_key, log_prob_key = "action", ACTION_LOG_PROB

    def __init__(
        self, config: PPORecipeConfig, state_dim: int, action_dim: int, normalizer: StateNormalizer | None = None
    ) -> None:
        super().__init__()
        cfg = config.ppo
        self.normalizer = StateNormalizer(state_dim) if normalizer is None else normalizer
        mean = StateMLP(self.normalizer, 0, action_dim, cfg.hidden, cfg.activation, out_init_scale=0.01)
        self.actor = gaussian_actor(
            GaussianHead(mean, cfg.init_log_std, tuple(cfg.std_range)), [keys.STATE], self.action_key, self.log_prob_key
        )
        self.critic = ValueOperator(StateMLP(self.normalizer, 0, 1, cfg.hidden, cfg.activation), in_keys=[keys.STATE])

    @property
    def policy(self) -> TensorDictModuleBase:
        return self.actor


def train(
    config: PPORecipeConfig,
    out: str | Path,
    *,
    resume: bool = False,
    logger: str = "csv",
    progress_bar: bool = True,
    make_agent: Callable[..., PPOAgent] = PPOAgent,
    check_inputs: Callable[[PPORecipeConfig], Any] | None = None,
) -> dict[str, Any]:
    """Train flat PPO per ``config`` into the run folder ``out``; returns the summary (also ``summary.json``).
    ``resume`` continues from ``out/checkpoint/`` up to the (possibly larger) ``env_steps`` (a
    folder without a checkpoint starts from the beginning). ``make_agent(config, state_dim,
    action_dim)`` builds the agent (another recipe's, with the :class:`PPOAgent` attributes); a
    normaliser that comes unfitted is fitted here. ``check_inputs(config)``, if given, checks what
    the agent reads (a prior's file) before anything is written."""
    if check_inputs is not None:
        check_inputs(config)
    run = RunFolder(out, config, resume, what=config.algo)
    resume = run.resume
    torch.manual_seed(config.seed)
    env = make_flat_env(config, run.episode_seed, config.num_envs)
    state_dim, action_dim = env.observation_spec[keys.STATE].shape[-1], env.action_spec.shape[-1]
    agent = make_agent(config, state_dim, action_dim)
    optimizers = {"ppo": make_optimizer(agent.actor, agent.critic, config.ppo)}
    if resume:
        run.restore(agent, optimizers)
    elif not bool(agent.normalizer.fitted):
        fit_normalizer(agent.normalizer, env, config.normalizer_steps)
    progress = run.progress
    loss, gae = make_loss(agent.actor, agent.critic, config.ppo, agent.action_key, agent.log_prob_key)
    eval_seed = config.seed + EVAL_SEED_OFFSET
    eval_env = make_flat_env(config, eval_seed, eval_batch_size(config.eval_episodes, config.num_envs))
    run.open_log(logger, exp_name=f"{config.algo}_{config.task}")
    remaining = (
        math.ceil(max(0, config.env_steps - progress["env_steps"]) / config.frames_per_batch) * config.frames_per_batch
    )

    def run_evaluation() -> dict[str, float]:
        return evaluate_episodes(eval_env, agent.policy, config.eval_episodes, eval_seed, config.episode_steps)

    if not resume:
        run.evaluate_if_due(run_evaluation, force=True)
    collector = (
        Collector(
            env,
            agent.policy,
            frames_per_batch=config.frames_per_batch,
            total_frames=remaining,
            auto_register_policy_transforms=False,
        )
        if remaining
        else None
    )
    with run.training(
        collector, desc=f"{config.algo} {config.task}", progress_bar=progress_bar, closing=(env, eval_env)
    ) as batches:
        for data in batches:
            progress["env_steps"] += data.numel()  # data: [num_envs, T]
            with torch.no_grad():
                gae(data)
            scalars = {f"ppo/{k}": v for k, v in ppo_update(loss, optimizers["ppo"], data, config.ppo).items()}
            collector.update_policy_weights_()
            run.end_batch(data, scalars, data.numel(), run_evaluation, agent, optimizers)
        final = functools.partial(evaluator, make_agent=make_agent)
        return run.finish(agent, optimizers, run_evaluation, evaluator=final, seed=config.seed, algo=config.algo)


def evaluator(
    config: PPORecipeConfig, agent_state: dict[str, Any], make_agent: Callable[..., PPOAgent] = PPOAgent
) -> Evaluator:
    """The evaluation of a checkpoint's agent (``agent_state``, built by ``make_agent`` as in :func:`train`)."""
    agent = make_agent(config, *flat_dims(config))
    agent.load_state_dict(agent_state)
    return flat_evaluator(config, agent.policy)


if __name__ == "__main__":  # python recipes/THIS.py ARGS: reskill train --recipe THIS.py ARGS
    from reskill_rl.cli import main

    raise SystemExit(main(["train", "--recipe", __file__, *sys.argv[1:]]))
