"""SPiRL with a closed-loop decoder (clvrai/spirl's ``spirl_cl``), on this package's skills (Figure 5).

    python recipes/spirl.py --task slippery_push --out runs/spirl/slippery_push/seed0
    reskill train --algo spirl --task slippery_push --out runs/spirl/slippery_push/seed0   # the same

A high-level SAC picks a skill latent ``z`` every H env steps; the skill model's closed-loop
decoder executes it, with no residual. SAC's entropy bonus becomes a divergence to the learned
skill prior, ``KL(pi(z|s) || p(z|s))``, here the real NVP prior's density, estimated by Monte
Carlo from the one reparameterised sample SAC draws: ``log pi(z|s) - log p(z|s)``, averaged over
the latent's Z dimensions as SPiRL's analytic KL is (``kl.mean(-1)``). The temperature alpha is
learned toward a target divergence per dimension (SPiRL's kitchen and block configs: 5).

    env        SkillEnv(use_prior=False, no residual): action z [Z] -> H decoded env steps, summed reward
    modules    tanh-Gaussian actor over z in [-2, 2] (state-dependent std) whose log_prob is the divergence
               to the prior (reskill_rl.agent.spirl.PriorRatioTanhNormal), Q(s, z), MLPs over the skills' normaliser
    collector  Collector(env, actor, frames_per_batch skills)
    buffer     TensorDictReplayBuffer(LazyTensorStorage(buffer_size)) of skill transitions
    loss       TorchRL's SACLoss on that actor, D = (log pi - log p) / Z: actor alpha * D - Q, target
               Q' - alpha * D' cut at every episode end, the time limit too, as SPiRL's sampler
               has it, alpha's loss -log(alpha) * (D - target): SPiRL's
    loop       per batch: extend, utd_ratio x skills updates; evaluate / log / checkpoint when due

gamma discounts per skill, as SPiRL's high level does. Settings: ``recipes/configs/spirl/default.yaml``.
"""

from __future__ import annotations

import copy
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
from torchrl.envs.utils import ExplorationType
from torchrl.modules import ProbabilisticActor, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate

from reskill_rl import keys
from reskill_rl.agent.networks import StateMLP
from reskill_rl.agent.skill_env import SkillEnv
from reskill_rl.agent.spirl import PriorRatioTanhNormal
from reskill_rl.modules import SkillModel
from reskill_rl.training.config import RecipeConfig
from reskill_rl.training.evaluation import EVAL_SEED_OFFSET, Evaluator, eval_batch_size
from reskill_rl.training.reskill import check_inputs, evaluate
from reskill_rl.training.runs import RunFolder
from reskill_rl.training.sac import SACSettings, make_optimizer, sac_update

TRANSITION_KEYS = (
    keys.STATE,
    keys.HL_ACTION,
    ("next", keys.STATE),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", keys.SKILL_LEN),
)
"""What the replay buffer keeps of each skill step (``g`` is the skill latent itself here)."""


@dataclass
class SPiRLConfig(SACSettings, RecipeConfig):
    """SPiRL: :class:`~reskill_rl.training.config.RecipeConfig` and the high level's
    :class:`~reskill_rl.training.sac.SACSettings`, whose steps are skills (``frames_per_batch``,
    ``utd_ratio`` per skill, ``batch_size`` and ``buffer_size`` in skill transitions, 100k: every
    skill of 1M env steps; ``gamma`` per skill; ``update_after`` still in env steps, while the
    policy near the prior's scale collects), plus

    Attributes:
        skills: a shipped skill model or a ``skills.pt`` (``None``: the task family's default).
        target_divergence: the divergence ``alpha`` steers toward, in nats per latent dimension:
            the log-ratio is divided by Z, as SPiRL's analytic KL is averaged over the latent's
            dimensions (``kl.mean(-1)``), so that its target (5) means what it does there.
        max_divergence: each sample's divergence is clamped to ``[-max_divergence,
            max_divergence]`` (SPiRL's ``max_divergence_range``, 100): far from the prior's
            support the flow's log-density has no floor, and one such sample times a large
            ``alpha`` swamps the Q-targets. The clamp bounds the value only: its gradient is the
            unclamped one (:class:`~reskill_rl.agent.spirl.PriorRatioTanhNormal`).
        latent_range: the high level's ``z`` is ``latent_range * tanh(u)`` (SPiRL's
            ``max_action_range``, 2, for its unit-variance prior; the skill VAE's latent prior is a
            unit Gaussian too); unbounded, the policy goes where the critic extrapolates.

    The Q-target does not bootstrap past an episode's time limit, as SPiRL's sampler forces
    ``done`` at the timeout (``SACLoss`` reads ``done`` as terminal). The runs of the superseded
    choices (the total divergence, bootstrapping through the timeout, no clamp, no squashing) and
    what they measured: docs/baselines.md, "SPiRL's versions".
    """

    ALGO = "spirl"
    REPLAY_BUFFER = True
    REMOVED = {"divergence_per_dim": True, "timeout_is_terminal": True}
    algo: str = "spirl"
    skills: str | None = None
    frames_per_batch: int = 8
    buffer_size: int = 100_000
    update_after: int = 5_000
    alpha_init: float = 0.1
    target_divergence: float = 5.0
    max_divergence: float = 100.0
    latent_range: float = 2.0

    def __post_init__(self):
        super().__post_init__()
        self.check_sac_settings(self.num_envs, "SPiRL")
        if not self.max_divergence > 0:
            raise ValueError(f"bad SPiRL config: max_divergence must be > 0, got {self.max_divergence!r}")
        if not self.latent_range > 0:
            raise ValueError(f"bad SPiRL config: latent_range must be > 0, got {self.latent_range!r}")


Config = SPiRLConfig
"""The recipe's config, by the name :mod:`reskill_rl.recipes` looks up."""


class SPiRLAgent(nn.Module):
    """The actor (``state [S] -> g = z [Z]``, :class:`~reskill_rl.agent.spirl.PriorRatioTanhNormal`), the Q-network
    (``(state, g) -> state_action_value [1]``) and :attr:`loss`, TorchRL's ``SACLoss`` over them
    with ``target_entropy = -target_divergence`` (its two Q-nets, targets and ``log_alpha`` are in
    this module's ``state_dict``). The skill model's flow is read, never trained."""

    def __init__(self, skill_model: SkillModel, config: SPiRLConfig) -> None:
        super().__init__()
        norm = copy.deepcopy(skill_model.normalizer).requires_grad_(False)
        z_dim = skill_model.z_dim
        trunk = nn.Sequential(StateMLP(norm, 0, 2 * z_dim, config.hidden, config.activation), NormalParamExtractor())
        self.actor = ProbabilisticActor(
            TensorDictModule(trunk, in_keys=[keys.STATE], out_keys=["loc", "scale"]),
            in_keys={"loc": "loc", "scale": "scale", "state": keys.STATE},
            out_keys=[keys.HL_ACTION],
            distribution_class=PriorRatioTanhNormal,
            distribution_kwargs={
                "prior": skill_model.prior_forward_module(),
                "latent_range": config.latent_range,
                "max_divergence": config.max_divergence,
            },
        )
        self.qvalue = ValueOperator(
            StateMLP(norm, z_dim, 1, config.hidden, config.activation),
            in_keys=[keys.STATE, keys.HL_ACTION],
            out_keys=["state_action_value"],
        )
        self.loss = SACLoss(
            self.actor,
            self.qvalue,
            num_qvalue_nets=2,
            loss_function="l2",
            alpha_init=config.alpha_init,
            target_entropy=-float(config.target_divergence),
        )
        self.loss.set_keys(action=keys.HL_ACTION)
        self.loss.make_value_estimator(gamma=config.gamma)
        self.loss.set_keys(terminated="done")  # SPiRL's sampler forces done at the timeout: TD(0) stops at any end
        _ = self.loss.target_entropy  # registers its lazily made buffer now, so a checkpoint loads into a fresh loss


def make_skill_env(config: SPiRLConfig, skill_model: SkillModel, seed: int, num_envs: int) -> SkillEnv:
    """SPiRL's skill env: actions are skill latents ``z`` (no flow), decoded with no residual."""
    return SkillEnv(config.env_id, skill_model, None, num_envs=num_envs, use_prior=False, seed=seed, **config.env)


def train(
    config: SPiRLConfig,
    out: str | Path,
    *,
    resume: bool = False,
    logger: str = "csv",
    progress_bar: bool = True,
    missing_replay_buffer: str = "refuse",
) -> dict[str, Any]:
    """Train SPiRL per ``config`` into the run folder ``out``; returns the summary (also ``summary.json``).
    ``resume`` continues from ``out/checkpoint/``, replay buffer included, up to the (possibly larger)
    ``env_steps``; ``missing_replay_buffer="empty"`` lets it go on without the buffer (:class:`RunFolder`)."""
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(config.buffer_size), batch_size=config.batch_size)
    torch.manual_seed(config.seed)  # before the skill model is built: the random stream of a run is as it was
    skill_model = check_inputs(config)  # the skills and the task overrides, before anything is written
    run = RunFolder(
        out, config, resume, what="SPiRL", replay_buffers={"": buffer}, missing_replay_buffer=missing_replay_buffer
    )
    resume = run.resume  # False for a folder without a checkpoint: it starts from the beginning
    agent = SPiRLAgent(skill_model, config)
    optimizers = {"sac": make_optimizer(agent.loss, config.lr)}
    if resume:
        run.restore(agent, optimizers)
    target = SoftUpdate(agent.loss, tau=config.tau)
    progress = run.progress

    env = make_skill_env(config, skill_model, run.episode_seed, config.num_envs)
    eval_seed = config.seed + EVAL_SEED_OFFSET
    eval_env = make_skill_env(config, skill_model, eval_seed, eval_batch_size(config.eval_episodes, config.num_envs))
    run.open_log(logger, exp_name=f"spirl_{config.task}")
    horizon = skill_model.horizon
    remaining = (
        math.ceil(max(0, config.env_steps - progress["env_steps"]) / horizon / config.frames_per_batch)
        * config.frames_per_batch
    )

    def run_evaluation() -> dict[str, float]:
        return evaluate(eval_env, agent.actor, config.eval_episodes, eval_seed)

    if not resume:
        run.evaluate_if_due(run_evaluation, force=True)
    collector = (
        Collector(
            env,
            agent.actor,
            frames_per_batch=config.frames_per_batch,
            total_frames=remaining,
            auto_register_policy_transforms=False,
        )
        if remaining
        else None
    )
    with run.training(
        collector, desc=f"spirl {config.task}", progress_bar=progress_bar, closing=(env, eval_env)
    ) as batches:
        for data in batches:
            steps = int(data.get(("next", keys.SKILL_LEN)).sum())  # data: [num_envs, T] skills
            progress["env_steps"] += steps
            buffer.extend(data.select(*TRANSITION_KEYS).reshape(-1))
            scalars: dict[str, float] = {}
            updated = run.replay_ready(config.update_after)
            if updated:
                updates = max(1, round(config.utd_ratio * data.numel()))
                result = sac_update(agent.loss, optimizers["sac"], target, buffer, updates)
                result["kl"] = -result.pop("entropy")  # SACLoss's "entropy" is -(log pi - log p)
                scalars.update({f"spirl/{k}": v for k, v in result.items()})
                collector.update_policy_weights_()
            run.end_batch(data, scalars, steps, run_evaluation, agent, optimizers, updated)
        return run.finish(
            agent,
            optimizers,
            run_evaluation,
            evaluator=evaluator,
            seed=config.seed,
            algo=config.algo,
            skills=config.skills,
        )


def evaluator(config: SPiRLConfig, agent_state: dict[str, Any]) -> Evaluator:
    """The evaluation of a checkpoint's agent (``agent_state``) on the run's skills."""
    skill_model = check_inputs(config)
    agent = SPiRLAgent(skill_model, config)
    agent.load_state_dict(agent_state)

    def run_evaluation(episodes: int, seed: int, exploration: ExplorationType) -> dict[str, float]:
        env = make_skill_env(config, skill_model, seed, eval_batch_size(episodes, config.num_envs))
        try:
            return evaluate(env, agent.actor, episodes, seed, exploration)
        finally:
            env.close()

    return run_evaluation


if __name__ == "__main__":  # python recipes/THIS.py ARGS: reskill train --recipe THIS.py ARGS
    from reskill_rl.cli import main

    raise SystemExit(main(["train", "--recipe", __file__, *sys.argv[1:]]))
