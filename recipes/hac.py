"""Hierarchical Actor-Critic (Levy et al., ICLR 2019) on the task's goals: the paper's HAC baseline (Figure 5).

    python recipes/hac.py --task table_cleanup --out runs/hac/table_cleanup/seed0
    reskill train --algo hac --task table_cleanup --out runs/hac/table_cleanup/seed0   # the same

The high level proposes a subgoal, a position of the task's object (the goal space of
``achieved_goal``/``desired_goal``, ``[3]``, in a box over the table), every up to H = 10 env
steps; the low level, a goal-conditioned policy on raw actions, tries to reach it (within
``subgoal_threshold``) in those H steps. Both learn off-policy from HAC's transitions (hindsight
action and goal transitions, subgoal testing with its ``-H`` penalty;
:mod:`reskill_rl.agent.hindsight`), with rewards ``-1`` per action until the level's goal is
reached and ``0`` there (terminal), and Q-values bounded to ``[-H, 0]`` at both levels.

    env        the task's TorchRL env, num_envs batched (make_env(num_envs=N)):
               state [S] = observation + desired_goal [3]
    modules    per level a deterministic tanh actor and a critic -H * sigmoid(MLP(s, a)), over one
               StateNormalizer (the goal slot normalised by the subgoal box); HACPolicy runs both levels
    collector  Collector(env, HACPolicy, frames_per_batch): the hierarchy's exploration and subgoal tests
    buffers    per level a TensorDictReplayBuffer(LazyTensorStorage(buffer_size)) of HAC's transitions
    loss       per level TorchRL's DDPGLoss (target actor and critic, SoftUpdate), its TD(0) target
               clipped to [-H, 0] (:class:`~reskill_rl.training.hac.ClippedTD0Estimator`)
    loop       per batch: relabel the finished episodes, extend both buffers, ``updates_per_batch``
               updates per level; evaluate / log / checkpoint when due

Why DDPG: HAC's paper and code use it at every level, with HAC's exploration (Gaussian noise
plus random actions on a deterministic actor) and subgoal testing (the same actor without them);
SAC's entropy bonus would add to the values that HAC's rewards, penalty and [-H, 0] bound are
scaled for.
Written by hand (TorchRL has no HAC): the hindsight relabelling and the subgoal-test bookkeeping
(:mod:`reskill_rl.agent.hindsight`, :class:`~reskill_rl.agent.hac.HACPolicy`) and the clip of the
target. Differences from the paper: docs/baselines.md. The replay buffers are saved beside the
checkpoint (components ``replay_buffer.low``, ``replay_buffer.high``). Settings: ``recipes/configs/hac/default.yaml``.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.objectives import SoftUpdate

from reskill_rl import keys
from reskill_rl.agent.hac import SubgoalBox, TaskGoalTest, within
from reskill_rl.agent.hindsight import GoalTest, complete_episodes, hac_transitions
from reskill_rl.envs.fetch_base import FetchTaskEnv
from reskill_rl.envs.registration import env_class
from reskill_rl.training.evaluation import EVAL_SEED_OFFSET, Evaluator, eval_batch_size, evaluate_episodes
from reskill_rl.training.flat import FlatConfig, flat_dims, flat_evaluator, make_flat_env
from reskill_rl.training.hac import HACAgent, update_levels
from reskill_rl.training.runs import RunFolder

LEVELS = ("low", "high")
"""HAC's two levels, the keys of the recipe's losses, optimisers and buffers."""

GOAL_DIM = 3
"""Every Fetch task's goal space: the object's position (``achieved_goal``, :data:`reskill_rl.keys.ACHIEVED_GOAL`);
Franka Kitchen has no goal space, so no HAC."""


@dataclass
class HACConfig(FlatConfig):
    """HAC: :class:`~reskill_rl.training.flat.FlatConfig` plus

    Attributes:
        subgoal_horizon: H, the low level's env steps per subgoal; also the penalty ``-H`` and the bound
            of both levels' Q-values.
        subgoal_centre, subgoal_half_range: the box of subgoals (m, world frame, ``[3]`` each).
        subgoal_threshold: the low level reaches a subgoal within this distance (m, 3-D).
        test_prob: lambda, the probability that a new subgoal is tested.
        hindsight_goals: hindsight goals per segment (low level) and per episode (high level).
        noise_high, noise_low: each level's Gaussian exploration std (in ``[-1, 1]`` action units).
        random_action_prob: each level acts uniformly at random this often while exploring.
        frames_per_batch: env steps collected between two rounds of updates (over all envs).
        updates_per_batch: gradient steps per level after each batch. batch_size: transitions
            per update. buffer_size: each level's replay capacity in transitions.
        update_after: env steps before the first update.
        gamma: discount per action of a level. tau: targets' soft-update rate. lr: Adam's (actor
            and critic). hidden, activation: the four MLPs.
    """

    ALGO = "hac"
    REPLAY_BUFFER = True
    algo: str = "hac"
    num_envs: int = 2
    subgoal_horizon: int = 10
    subgoal_centre: list[float] = field(default_factory=lambda: [1.35, 0.75, 0.55])
    subgoal_half_range: list[float] = field(default_factory=lambda: [0.5, 0.45, 0.15])
    subgoal_threshold: float = 0.04
    test_prob: float = 0.3
    hindsight_goals: int = 3
    noise_high: float = 0.1
    noise_low: float = 0.1
    random_action_prob: float = 0.2
    frames_per_batch: int = 100
    updates_per_batch: int = 40
    batch_size: int = 1024
    buffer_size: int = 500_000
    update_after: int = 1_000
    gamma: float = 0.98
    tau: float = 0.05
    lr: float = 1e-3
    hidden: list[int] = field(default_factory=lambda: [64, 64, 64])
    activation: str = "relu"

    def __post_init__(self):
        super().__post_init__()
        SubgoalBox(
            self.subgoal_centre, self.subgoal_half_range
        )  # a clear error for a bad box (of any size: tests use 2-d)
        if self.frames_per_batch < 1 or self.frames_per_batch % self.num_envs:
            raise ValueError(
                f"frames_per_batch ({self.frames_per_batch}) must be a positive multiple of num_envs ({self.num_envs})"
            )
        if not (
            self.subgoal_horizon >= 1
            and self.subgoal_threshold > 0
            and 0 <= self.test_prob <= 1
            and self.hindsight_goals >= 1
            and self.noise_high >= 0
            and self.noise_low >= 0
            and 0 <= self.random_action_prob <= 1
        ):
            raise ValueError(
                "bad HAC config: subgoal_horizon, hindsight_goals >= 1; subgoal_threshold > 0; "
                "noise_high, noise_low >= 0; "
                "test_prob, random_action_prob in [0, 1]"
            )
        if not (
            self.updates_per_batch >= 1
            and self.batch_size >= 1
            and self.buffer_size >= self.batch_size
            and 0 < self.gamma <= 1
            and 0 < self.tau <= 1
            and self.lr > 0
            and self.update_after >= 0
        ):
            raise ValueError(
                "bad HAC config: updates_per_batch >= 1; buffer_size >= batch_size >= 1; gamma, tau in (0, 1]; "
                "lr > 0; update_after >= 0"
            )


Config = HACConfig
"""The recipe's config, by the name :mod:`reskill_rl.recipes` looks up."""


def store_episodes(
    episodes: list[TensorDictBase],
    buffers: dict[str, TensorDictReplayBuffer],
    box: SubgoalBox,
    config: HACConfig,
    reached_subgoal: GoalTest,
    reached_task: GoalTest,
) -> dict[str, float]:
    """Add HAC's transitions of the finished ``episodes`` (:func:`~reskill_rl.agent.hindsight.hac_transitions`)
    to the levels' ``buffers``; returns the fraction of their segments whose subgoal was reached
    (``hac/subgoals_reached``) and that were penalised (``hac/penalties``), none without episodes."""
    segments = reached = penalties = 0
    for episode in episodes:
        parts = hac_transitions(
            episode, box, config.subgoal_horizon, config.hindsight_goals, reached_subgoal, reached_task
        )
        buffers["low"].extend(torch.cat([parts["low"], parts["low_goal"]]))
        buffers["high"].extend(torch.cat([parts["high_action"], parts["high_penalty"], parts["high_goal"]]))
        segments += parts["high_action"].numel()
        reached += int(parts["low"].get(("next", "terminated")).sum())  # a segment ends where its subgoal is reached
        penalties += parts["high_penalty"].numel()
    return {"hac/subgoals_reached": reached / segments, "hac/penalties": penalties / segments} if segments else {}


def train(
    config: HACConfig,
    out: str | Path,
    *,
    resume: bool = False,
    logger: str = "csv",
    progress_bar: bool = True,
    missing_replay_buffer: str = "refuse",
) -> dict[str, Any]:
    """Train HAC per ``config`` into the run folder ``out``; returns the summary (also ``summary.json``).
    ``resume`` continues from ``out/checkpoint/``, replay buffers included, up to the (possibly
    larger) ``env_steps``; the episodes unfinished at the checkpoint are dropped (the resumed envs start new
    ones); ``missing_replay_buffer="empty"`` lets it go on without the buffers (:class:`RunFolder`)."""
    if not issubclass(env_class(config.env_id), FetchTaskEnv):  # these checks before the run folder is written
        raise ValueError(
            f"HAC needs a task whose goal is an object's position (achieved_goal), a Fetch task; {config.task} has none"
        )
    if len(config.subgoal_centre) != GOAL_DIM:
        raise ValueError(
            f"the subgoal box must be {GOAL_DIM}-d, a position like every task's goal; got {config.subgoal_centre}"
        )
    buffers = {
        level: TensorDictReplayBuffer(storage=LazyTensorStorage(config.buffer_size), batch_size=config.batch_size)
        for level in LEVELS
    }
    run = RunFolder(
        out, config, resume, what="HAC", replay_buffers=buffers, missing_replay_buffer=missing_replay_buffer
    )
    resume = run.resume  # False for a folder without a checkpoint: it starts from the beginning
    torch.manual_seed(config.seed)
    env = make_flat_env(config, run.episode_seed, config.num_envs)
    agent = HACAgent(env.observation_spec[keys.STATE].shape[-1], env.action_spec.shape[-1], config)
    if not resume:
        agent.fit_normalizer(env, config.normalizer_steps)
    losses = {level: getattr(agent, level).make_loss(config) for level in LEVELS}
    optimizers = {level: getattr(agent, level).make_optimizer(config.lr) for level in LEVELS}
    if resume:
        run.restore(agent, optimizers)
    targets = {level: SoftUpdate(loss, tau=config.tau) for level, loss in losses.items()}
    task_goal = TaskGoalTest(config.env_id, config.env)

    def reached_subgoal(achieved: Tensor, goal: Tensor) -> Tensor:
        return within(achieved, goal, config.subgoal_threshold)

    progress = run.progress
    eval_seed = config.seed + EVAL_SEED_OFFSET
    eval_env = make_flat_env(config, eval_seed, eval_batch_size(config.eval_episodes, config.num_envs))
    eval_policy = agent.policy(config)
    run.open_log(logger, exp_name=f"hac_{config.task}")
    remaining = (
        math.ceil(max(0, config.env_steps - progress["env_steps"]) / config.frames_per_batch) * config.frames_per_batch
    )

    def run_evaluation() -> dict[str, float]:
        return evaluate_episodes(eval_env, eval_policy, config.eval_episodes, eval_seed, config.episode_steps)

    if not resume:
        run.evaluate_if_due(run_evaluation, force=True)
    collector = (
        Collector(
            env,
            agent.policy(config),
            frames_per_batch=config.frames_per_batch,
            total_frames=remaining,
            auto_register_policy_transforms=False,
        )
        if remaining
        else None
    )
    carry = [None] * config.num_envs
    with run.training(
        collector, desc=f"hac {config.task}", progress_bar=progress_bar, closing=(env, eval_env, task_goal)
    ) as batches:
        for data in batches:
            progress["env_steps"] += data.numel()  # data: [num_envs, T]
            episodes, carry = complete_episodes(data, carry)
            scalars = store_episodes(episodes, buffers, agent.box, config, reached_subgoal, task_goal)
            updated = run.replay_ready(config.update_after) and all(
                len(b) >= config.batch_size for b in buffers.values()
            )
            if updated:
                scalars.update(update_levels(losses, optimizers, targets, buffers, config.updates_per_batch))
            run.end_batch(data, scalars, data.numel(), run_evaluation, agent, optimizers, updated)
        return run.finish(agent, optimizers, run_evaluation, evaluator=evaluator, seed=config.seed, algo=config.algo)


def evaluator(config: HACConfig, agent_state: dict[str, Any]) -> Evaluator:
    """The evaluation of a checkpoint's agent (``agent_state``: both levels with their losses'
    target copies); sampling (``ExplorationType.RANDOM``) adds HAC's exploration noise and subgoal tests."""
    agent = HACAgent(*flat_dims(config), config)
    for level in LEVELS:
        getattr(agent, level).make_loss(config)
    agent.load_state_dict(agent_state)
    return flat_evaluator(config, agent.policy(config))


if __name__ == "__main__":  # python recipes/THIS.py ARGS: reskill train --recipe THIS.py ARGS
    from reskill_rl.cli import main

    raise SystemExit(main(["train", "--recipe", __file__, *sys.argv[1:]]))
