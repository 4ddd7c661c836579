"""Flat SAC on raw actions: the paper's SAC baseline (Figure 5).

    python recipes/sac.py --task slippery_push --out runs/sac/slippery_push/seed0
    reskill train --algo sac --task slippery_push --out runs/sac/slippery_push/seed0   # the same

The composition, in the shape of TorchRL's ``sota-implementations/sac``:

    env        the task's TorchRL env, num_envs batched (make_env(num_envs=N)): state [S] -> action [4], sparse reward
    modules    TanhNormal actor (state-dependent std) and a Q-network Q(s, a), MLPs over normalised states
    collector  Collector(env, actor, frames_per_batch, init_random_frames): uniform actions at first
    buffer     TensorDictReplayBuffer(LazyTensorStorage(buffer_size)), uniform minibatches
    loss       SACLoss (two Q-nets, learned temperature toward entropy -A), SoftUpdate of the targets;
               its forward captured into one graph (compile: aot_eager, the same arithmetic; see compile_loss)
    loop       per batch: extend the buffer, utd_ratio x frames updates; evaluate / log / checkpoint when due

SpinningUp's SAC defaults. The replay buffer is saved with the checkpoint (TorchRL's ``dump``),
so a resumed run continues with the same data.
Settings: ``recipes/configs/sac/default.yaml`` (:class:`SACRecipeConfig`).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate

from reskill_rl import keys
from reskill_rl.agent.networks import StateMLP
from reskill_rl.modules import StateNormalizer
from reskill_rl.training.device import learner_device
from reskill_rl.training.evaluation import EVAL_SEED_OFFSET, Evaluator, eval_batch_size, evaluate_episodes
from reskill_rl.training.flat import FlatConfig, fit_normalizer, flat_dims, flat_evaluator, make_flat_env
from reskill_rl.training.runs import RunFolder
from reskill_rl.training.sac import LOSS_COMPILE, SACSettings, compile_loss, make_optimizer, sac_update

TRANSITION_KEYS = (
    keys.STATE,
    "action",
    ("next", keys.STATE),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
)
"""What the replay buffer keeps of each collected step."""


@dataclass
class SACRecipeConfig(SACSettings, FlatConfig):
    """Flat SAC: :class:`~reskill_rl.training.flat.FlatConfig` and
    :class:`~reskill_rl.training.sac.SACSettings` (steps are env steps; SpinningUp's defaults) plus

    Attributes:
        init_random_frames: the first env steps take uniformly random actions (SpinningUp's
            ``start_steps``).
        compile: how the loss runs in the updates (:func:`~reskill_rl.training.sac.compile_loss`):
            ``"aot_eager"`` captured into one ATen graph at the first update, bit-identical to
            ``"none"`` (eager) and faster.
    """

    ALGO = "sac"
    REPLAY_BUFFER = True
    LEARNER_DEVICE = True
    algo: str = "sac"
    num_envs: int = 1
    init_random_frames: int = 10_000
    compile: str = "aot_eager"

    def __post_init__(self):
        super().__post_init__()
        self.check_sac_settings(self.num_envs, "SAC")
        if self.init_random_frames < 0:
            raise ValueError(f"init_random_frames must be >= 0, got {self.init_random_frames}")
        if self.compile not in LOSS_COMPILE:
            raise ValueError(f"compile must be one of {LOSS_COMPILE}, got {self.compile!r}")


Config = SACRecipeConfig
"""The recipe's config, by the name :mod:`reskill_rl.recipes` looks up."""


class SACAgent(nn.Module):
    """The normaliser, the actor (``state [S] -> action [A]`` in ``[-1, 1]``, TanhNormal) and the
    Q-network (``(state, action) -> state_action_value [1]``), and :attr:`loss`, TorchRL's
    ``SACLoss`` over them, which holds the two Q-nets, their targets and the temperature (all in
    this module's ``state_dict``), compiled per ``config.compile``. Call :meth:`make_loss` once the
    normaliser is fitted: the Q-nets the loss copies carry its statistics."""

    def __init__(self, state_dim: int, action_dim: int, config: SACRecipeConfig) -> None:
        super().__init__()
        self.normalizer = StateNormalizer(state_dim)
        self.action_dim = action_dim
        trunk = nn.Sequential(
            StateMLP(self.normalizer, 0, 2 * action_dim, config.hidden, config.activation), NormalParamExtractor()
        )
        self.actor = ProbabilisticActor(
            TensorDictModule(trunk, in_keys=[keys.STATE], out_keys=["loc", "scale"]),
            in_keys=["loc", "scale"],
            out_keys=["action"],
            distribution_class=TanhNormal,
            distribution_kwargs={"low": -1.0, "high": 1.0},
        )
        self.qvalue = ValueOperator(
            StateMLP(self.normalizer, action_dim, 1, config.hidden, config.activation),
            in_keys=[keys.STATE, "action"],
            out_keys=["state_action_value"],
        )
        self.loss: SACLoss | None = None

    def make_loss(self, config: SACRecipeConfig) -> SACLoss:
        self.loss = SACLoss(
            self.actor,
            self.qvalue,
            num_qvalue_nets=2,
            loss_function="l2",
            alpha_init=config.alpha_init,
            target_entropy=-float(self.action_dim),
        )
        self.loss.make_value_estimator(gamma=config.gamma)
        _ = self.loss.target_entropy  # registers its lazily made buffer now, so a checkpoint loads into a fresh loss
        return compile_loss(self.loss, config.compile)  # lazily: an evaluator's loss, never called, costs nothing


def train(
    config: SACRecipeConfig,
    out: str | Path,
    *,
    resume: bool = False,
    logger: str = "csv",
    progress_bar: bool = True,
    missing_replay_buffer: str = "refuse",
    device: str = "cpu",
) -> dict[str, Any]:
    """Train flat SAC per ``config`` into the run folder ``out``; returns the summary (also ``summary.json``).
    ``resume`` continues from ``out/checkpoint/``, replay buffer included, up to the (possibly larger)
    ``env_steps``; ``missing_replay_buffer="empty"`` lets it go on without the buffer (:class:`RunFolder`).
    ``device`` holds the agent, the loss, the buffer and the envs' tensors (their simulators on the CPU)."""
    device = learner_device(device)
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(config.buffer_size, device=device), batch_size=config.batch_size
    )
    run = RunFolder(
        out, config, resume, what="SAC", replay_buffers={"": buffer}, missing_replay_buffer=missing_replay_buffer
    )
    resume = run.resume  # False for a folder without a checkpoint: it starts from the beginning
    torch.manual_seed(config.seed)
    env = make_flat_env(config, run.episode_seed, config.num_envs, device)
    state_dim, action_dim = env.observation_spec[keys.STATE].shape[-1], env.action_spec.shape[-1]
    agent = SACAgent(state_dim, action_dim, config).to(device)
    if not resume:
        fit_normalizer(agent.normalizer, env, config.normalizer_steps)
    loss = agent.make_loss(config)
    optimizers = {"sac": make_optimizer(loss, config.lr)}
    if resume:
        run.restore(agent, optimizers)
    target = SoftUpdate(loss, tau=config.tau)
    progress = run.progress
    eval_seed = config.seed + EVAL_SEED_OFFSET
    eval_env = make_flat_env(config, eval_seed, eval_batch_size(config.eval_episodes, config.num_envs), device)
    run.open_log(logger, exp_name=f"sac_{config.task}")
    remaining = (
        math.ceil(max(0, config.env_steps - progress["env_steps"]) / config.frames_per_batch) * config.frames_per_batch
    )

    def run_evaluation() -> dict[str, float]:
        return evaluate_episodes(eval_env, agent.actor, config.eval_episodes, eval_seed, config.episode_steps)

    if not resume:
        run.evaluate_if_due(run_evaluation, force=True)
    collector = (
        Collector(
            env,
            agent.actor,
            frames_per_batch=config.frames_per_batch,
            total_frames=remaining,
            init_random_frames=max(0, config.init_random_frames - progress["env_steps"]),
            auto_register_policy_transforms=False,
        )
        if remaining
        else None
    )
    with run.training(
        collector, desc=f"sac {config.task}", progress_bar=progress_bar, closing=(env, eval_env)
    ) as batches:
        for data in batches:
            progress["env_steps"] += data.numel()  # data: [num_envs, T]
            buffer.extend(data.select(*TRANSITION_KEYS).reshape(-1))
            scalars: dict[str, float] = {}
            updated = run.replay_ready(config.update_after)
            if updated:
                updates = max(1, round(config.utd_ratio * data.numel()))
                scalars.update(
                    {f"sac/{k}": v for k, v in sac_update(loss, optimizers["sac"], target, buffer, updates).items()}
                )
                collector.update_policy_weights_()
            run.end_batch(data, scalars, data.numel(), run_evaluation, agent, optimizers, updated)
        on = {"device": str(device)} if device.type != "cpu" else {}
        return run.finish(
            agent, optimizers, run_evaluation, evaluator=evaluator, seed=config.seed, algo=config.algo, **on
        )


def evaluator(config: SACRecipeConfig, agent_state: dict[str, Any]) -> Evaluator:
    """The evaluation of a checkpoint's agent (``agent_state``: the actor, the loss's Q-nets and temperature)."""
    agent = SACAgent(*flat_dims(config), config)
    agent.make_loss(config)
    agent.load_state_dict(agent_state)
    return flat_evaluator(config, agent.actor)


if __name__ == "__main__":  # python recipes/THIS.py ARGS: reskill train --recipe THIS.py ARGS
    from reskill_rl.cli import main

    raise SystemExit(main(["train", "--recipe", __file__, *sys.argv[1:]]))
