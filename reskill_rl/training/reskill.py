"""The ReSkill recipe: skill env, two-level policy, one collector, two PPO losses (appendix B).

Read it like TorchRL's ``sota-implementations/ppo``: ``make_*`` functions build the pieces from a
:class:`~reskill_rl.training.reskill_config.ReSkillConfig`, and :func:`train_reskill` is the loop

    for data in collector:                 # [N, T] skills, each with [H] inner steps
        high-level GAE + PPO on the skill rows (discount gamma ** skill_len)
        residual GAE + PPO on the valid inner-step rows
        set the gate's env-step count; collector.update_policy_weights_()
        evaluate / log / checkpoint when due

It lives in the package so that ``reskill train`` runs from any install.

A run folder holds ``config.json``, ``checkpoint.pt`` (all weights, optimisers, the step count
and RNG states; loads with ``weights_only=True``), ``metrics.csv`` (one row per evaluation),
``summary.json`` and TorchRL's logger folder (``logs/`` or an offline wandb run).
"""

from __future__ import annotations

import copy
import functools
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.data import SamplerWithoutReplacement, TensorDictReplayBuffer, TensorStorage
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE
from tqdm.auto import tqdm

from reskill_rl import keys
from reskill_rl.agent.batches import finished_episodes, high_level_batch, low_level_batch, valid_steps
from reskill_rl.agent.gate import ResidualGate
from reskill_rl.agent.networks import (
    RESIDUAL_IN_KEYS,
    GaussianHead,
    ResidualPolicy,
    StateMLP,
    high_level_actor,
    residual_actor,
)
from reskill_rl.agent.policy import ReSkillPolicy
from reskill_rl.agent.skill_env import SkillEnv
from reskill_rl.envs.params import HORIZON, resolve
from reskill_rl.envs.registration import env_class
from reskill_rl.files import load_weights_only, remove_stale_tmp, save_torch_atomic, write_json_atomic
from reskill_rl.modules import SkillModel, check_state_size, load_skill_model
from reskill_rl.shipped import resolve_skills
from reskill_rl.training.reskill_config import PPOConfig, ReSkillConfig
from reskill_rl.training.run_logger import RunLogger

CHECKPOINT, CONFIG, METRICS, SUMMARY = "checkpoint.pt", "config.json", "metrics.csv", "summary.json"
EVAL_SEED_OFFSET = 1_000_003
"""Evaluation episodes are seeded ``seed + EVAL_SEED_OFFSET + i``, apart from training's."""


# -- building blocks ------------------------------------------------------------------------------
def skills_path(config: ReSkillConfig) -> Path:
    """The configured skill checkpoint (a shipped name or a path), or the default shipped model
    of the task's family."""
    return resolve_skills(config.skills, config.env_id)


class Agent(nn.Module):
    """The trainable parts: high-level actor and critic, residual policy (with its gate) and critic.

    ``policy`` (a :class:`~reskill_rl.agent.policy.ReSkillPolicy`) is what the collector runs.
    """

    def __init__(self, skill_model: SkillModel, config: ReSkillConfig) -> None:
        super().__init__()
        # a copy: sharing the skill model's own normaliser would tie the two modules' devices and
        # pickling (collectors send the policy to workers as a stateless, meta-device copy)
        norm = copy.deepcopy(skill_model.normalizer).requires_grad_(False)
        z_dim, a_dim = skill_model.z_dim, skill_model.action_dim
        hl, ll = config.hl, config.ll

        def head(cfg: PPOConfig, extra: int, out: int) -> GaussianHead:
            mean = StateMLP(norm, extra, out, cfg.hidden, cfg.activation, out_init_scale=0.01)
            return GaussianHead(mean, cfg.init_log_std, tuple(cfg.std_range))

        self.hl_actor = high_level_actor(head(hl, 0, z_dim))
        self.hl_critic = ValueOperator(StateMLP(norm, 0, 1, hl.hidden, hl.activation), in_keys=[keys.STATE])
        gate = ResidualGate(config.gate_center, config.gate_rate, enabled=config.residual)
        self.residual = ResidualPolicy(head(ll, z_dim + a_dim, a_dim), gate, config.residual_noise_correlation)
        self.ll_actor = residual_actor(self.residual)
        self.ll_critic = ValueOperator(StateMLP(norm, z_dim + a_dim, 1, ll.hidden, ll.activation),
                                       in_keys=RESIDUAL_IN_KEYS)
        self.policy = ReSkillPolicy(self.hl_actor, self.residual)


def make_skill_env(config: ReSkillConfig, skill_model: SkillModel, residual: ResidualPolicy | None, seed: int,
                   num_envs: int | None = None, **env_kwargs: Any) -> SkillEnv:
    """The task's skill env; ``env_kwargs`` go to :class:`SkillEnv` (``record_frames``, ``frame_size``)."""
    return SkillEnv(config.env_id, skill_model, residual, num_envs=num_envs or config.num_envs, seed=seed,
                    **env_kwargs, **config.env)


def make_collector(config: ReSkillConfig, skill_model: SkillModel, agent: Agent, total_skills: int):
    """One collector over the skill env; ``workers > 1`` runs TorchRL's ``MultiSyncCollector``, whose
    workers read the residual from the synced policy (:class:`~reskill_rl.agent.policy.ReSkillPolicy`)."""
    common = dict(frames_per_batch=config.skills_per_batch, total_frames=total_skills, auto_register_policy_transforms=False)
    if config.workers == 1:
        env = make_skill_env(config, skill_model, agent.residual, config.seed)
        return Collector(env, agent.policy, **common)
    factories = [
        functools.partial(_worker_env, config, skill_model, config.seed + 1000 * rank) for rank in range(config.workers)
    ]
    return MultiSyncCollector(factories, agent.policy, **common)


def _worker_env(config: ReSkillConfig, skill_model: SkillModel, seed: int) -> SkillEnv:
    """A collector worker's env. One torch thread: two threads per process spin against the other
    workers on a small machine (a 40x slowdown was measured on 2 cores)."""
    torch.set_num_threads(1)
    return make_skill_env(config, skill_model, None, seed)


def make_loss(actor, value, cfg: PPOConfig, action_key: str, log_prob_key: str, steps_key=None):
    """``ClipPPOLoss`` and its ``GAE``; ``steps_key`` makes GAE discount by ``gamma ** steps``."""
    loss = ClipPPOLoss(actor, value, clip_epsilon=cfg.clip_epsilon, entropy_coeff=cfg.entropy_coeff,
                       critic_coeff=cfg.critic_coeff, loss_critic_type="l2", normalize_advantage=True)
    loss.set_keys(action=action_key, sample_log_prob=log_prob_key)
    advantage = GAE(gamma=cfg.gamma, lmbda=cfg.gae_lambda, value_network=value, average_gae=False)
    if steps_key is not None:
        advantage.set_keys(steps_to_next_obs=steps_key)
    return loss, advantage


def make_optimizer(actor, value, cfg: PPOConfig) -> torch.optim.Adam:
    return torch.optim.Adam([{"params": actor.parameters(), "lr": cfg.lr},
                             {"params": value.parameters(), "lr": cfg.critic_lr}])


def ppo_update(loss: ClipPPOLoss, optimizer: torch.optim.Optimizer, batch: TensorDictBase, cfg: PPOConfig) -> dict[str, float]:
    """Up to ``cfg.epochs`` passes of ``cfg.minibatches`` minibatches over ``batch`` (flat, advantages
    already computed), stopping once ``kl_approx > 1.5 * cfg.target_kl``; returns the mean of each
    loss output and ``epochs``, the passes made."""
    batch = batch.reshape(-1)
    size = max(1, math.ceil(batch.numel() / cfg.minibatches))
    # compilable: plain tensors for the buffer's counters instead of multiprocessing.Values, each of
    # which holds a named semaphore (five per buffer, two buffers per update; a killed run leaked
    # them into /dev/shm); the minibatches and the random stream are the same
    buffer = TensorDictReplayBuffer(storage=TensorStorage(batch, compilable=True), sampler=SamplerWithoutReplacement(),
                                    batch_size=size, compilable=True)
    params = [p for group in optimizer.param_groups for p in group["params"]]
    totals: dict[str, float] = {}
    count = epochs = 0
    stop = False
    while epochs < cfg.epochs and not stop:
        epochs += 1
        for minibatch in buffer:
            out = loss(minibatch)
            if cfg.target_kl is not None and float(out["kl_approx"]) > 1.5 * cfg.target_kl:
                stop = True  # this minibatch's step would move the policy too far
                break
            total = out["loss_objective"] + out["loss_critic"] + out.get("loss_entropy", 0.0)
            optimizer.zero_grad()
            total.backward()
            torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
            optimizer.step()
            for key, value in out.items():
                if value.numel() == 1:
                    totals[key] = totals.get(key, 0.0) + float(value.detach())
            count += 1
    return {**{key: value / max(count, 1) for key, value in totals.items()}, "epochs": float(epochs)}


# -- evaluation -----------------------------------------------------------------------------------
@torch.no_grad()
def evaluate(env: SkillEnv, policy: ReSkillPolicy, episodes: int, seed: int) -> dict[str, float]:
    """Deterministic policy (``g`` and the residual at their means, the gate as it is now) on
    ``episodes`` episodes seeded ``seed + i``: success rate (``is_success`` at the episode's
    last step) and mean episode return."""
    successes, returns = [], []
    skills_per_episode = math.ceil(env.episode_steps / env.horizon)
    rounds = math.ceil(episodes / env.num_envs)
    for r in range(rounds):
        env.set_seed(seed + r * env.num_envs)
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            rollout = env.rollout(skills_per_episode, policy, break_when_any_done=False)
        ended = finished_episodes(rollout)
        successes.append(ended["success"].float())
        returns.append(ended["episode_return"])
    success, ret = torch.cat(successes)[:episodes], torch.cat(returns)[:episodes]
    return {"success_rate": float(success.mean()), "episode_return": float(ret.mean())}


@torch.no_grad()
def record_episode(agent: Agent, skill_model: SkillModel, config: ReSkillConfig, seed: int, frame_size: int = 240):
    """Frames (uint8 ``[frame_size, frame_size, 3]``) of one deterministic episode seeded ``seed``,
    and whether it succeeded."""
    env = make_skill_env(config, skill_model, agent.residual, seed, num_envs=1, record_frames=True, frame_size=frame_size)
    try:
        result = evaluate(env, agent.policy, 1, seed)
        return env.frames, bool(result["success_rate"])
    finally:
        env.close()


# -- checkpoints ----------------------------------------------------------------------------------
def _optimizers(agent: Agent, config: ReSkillConfig) -> dict[str, torch.optim.Optimizer]:
    return {"hl": make_optimizer(agent.hl_actor, agent.hl_critic, config.hl),
            "ll": make_optimizer(agent.ll_actor, agent.ll_critic, config.ll)}


def save_checkpoint(path: Path, agent: Agent, optimizers, config: ReSkillConfig, progress: dict[str, Any]) -> None:
    """``{config, agent, optimizers, progress, torch RNG}``, written atomically (every random draw of
    training is torch's; the envs draw from their own seeded gymnasium RNGs)."""
    payload = {
        "config": config.to_dict(),
        "agent": agent.state_dict(),
        "optimizers": {name: opt.state_dict() for name, opt in optimizers.items()},
        "progress": progress,
        "torch_rng_state": torch.get_rng_state(),
    }
    save_torch_atomic(path, payload)


def read_checkpoint(path: Path) -> dict[str, Any]:
    """A checkpoint of :func:`save_checkpoint`; ``ValueError`` naming the file if it is unreadable."""
    payload = load_weights_only(path, "ReSkill checkpoint")
    if not isinstance(payload, dict) or not {"config", "agent", "progress"} <= set(payload):
        raise ValueError(f"{path} is not a ReSkill checkpoint (no config/agent/progress entries)")
    return payload


def load_agent(run_dir: str | Path) -> tuple[Agent, SkillModel, ReSkillConfig, dict[str, Any]]:
    """The agent of a run folder's last checkpoint: ``(agent, skill_model, config, progress)``."""
    path = Path(run_dir) / CHECKPOINT
    if not path.is_file():
        raise FileNotFoundError(f"no ReSkill checkpoint at {path}: train one with `reskill train --task TASK --out {run_dir}` "
                                "(a run writes its first at checkpoint_every env steps)")
    payload = read_checkpoint(path)
    config = ReSkillConfig.from_dict(payload["config"], source=str(run_dir))
    skill_model, _ = load_skill_model(skills_path(config))
    agent = Agent(skill_model, config)
    agent.load_state_dict(payload["agent"])
    return agent, skill_model, config, payload["progress"]


def check_inputs(config: ReSkillConfig) -> SkillModel:
    """The run's skill model, after checking everything a run reads before it writes anything:
    the skill checkpoint (readable, a skill model of the task's state size) and the task overrides.

    Raises:
        FileNotFoundError, SkillCheckpointError, ValueError, TypeError: naming the bad input.
    """
    task = env_class(config.env_id)
    env = dict(config.env)
    horizon = env.pop("horizon", None)
    if horizon is not None:
        HORIZON.validate("horizon", horizon)
    resolve(task.params, env, config.env_id)
    skill_model, _ = load_skill_model(skills_path(config))
    check_state_size(skill_model, task.layout.state_dim, f"{config.task} ({config.env_id})")
    return skill_model


def _prepare_run(out: Path, config: ReSkillConfig, resume: bool) -> bool:
    """Check the run folder ``out`` and write its ``config.json``; returns whether there is a
    checkpoint to continue from.

    A folder with a checkpoint is continued (``resume``, same config) or refused; a folder
    without one (the run was killed before its first checkpoint, or failed at its start) lost
    nothing, so it starts from the beginning, with this config, and says so.
    """
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out} is a file, not a run folder; choose another --out")
    path = out / CONFIG
    if (out / CHECKPOINT).is_file():
        if not resume:
            raise FileExistsError(f"{out} already holds a ReSkill run; continue it with `reskill train --resume {out}`, "
                                  "or choose another --out")
        on_disk = ReSkillConfig.from_dict(json.loads(path.read_text()), source=str(path)).to_dict()  # fills new defaults
        mine = config.to_dict()
        differs = sorted(k for k in mine if k != "env_steps" and on_disk.get(k) != mine[k])
        if differs:
            raise ValueError(f"{out} was trained with another config (differs in {differs}); continue it with its own, "
                             f"`reskill train --resume {out}`, or choose another --out")
        remove_stale_tmp(out)
        return True
    if resume and not path.is_file():
        raise FileNotFoundError(f"nothing to resume in {out}: no {CONFIG}; start a run there with "
                                f"`reskill train --task TASK --out {out}`")
    if path.is_file():
        print(f"{out} holds no checkpoint yet (its run stopped before the first one): starting from the beginning",
              file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_tmp(out)
    (out / SUMMARY).unlink(missing_ok=True)
    write_json_atomic(path, config.to_dict())
    return False


def source_commit() -> str | None:
    """The git commit of the package's checkout (``+dirty`` when tracked files of the package have
    uncommitted changes), or ``None`` for an install outside git: a run's summary names the code
    it started from. (The resolved config is in the run's ``config.json``.)"""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "reskill_rl"], cwd=root, capture_output=True,
                               text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return commit + ("+dirty" if dirty else "")


# -- the loop -------------------------------------------------------------------------------------
def train_reskill(config: ReSkillConfig, out: str | Path, *, resume: bool = False, logger: str = "csv",
                  progress_bar: bool = True) -> dict[str, Any]:
    """Train ReSkill per ``config`` into the run folder ``out``; returns the summary (also ``summary.json``).

    ``resume`` continues from ``out/checkpoint.pt``: same weights, optimisers, env-step count,
    torch RNG state and evaluation history, up to the (possibly larger) ``env_steps``
    of ``config``. The envs start fresh episodes, seeded from the seed and the step count.
    A folder without a checkpoint starts from the beginning, ``resume`` or not (see
    :func:`_prepare_run`). Inputs are checked (:func:`check_inputs`) before anything is written.
    """
    out = Path(out)
    skill_model = check_inputs(config)
    resume = _prepare_run(out, config, resume)
    torch.manual_seed(config.seed)
    agent = Agent(skill_model, config)
    optimizers = _optimizers(agent, config)
    progress: dict[str, Any] = {"env_steps": 0, "updates": 0, "wall_time_s": 0.0, "evaluations": [], "next_eval": 0,
                                "next_checkpoint": config.checkpoint_every, "commit": source_commit()}
    if resume:
        payload = read_checkpoint(out / CHECKPOINT)
        agent.load_state_dict(payload["agent"])
        for name, opt in optimizers.items():
            opt.load_state_dict(payload["optimizers"][name])
        progress = payload["progress"]
        torch.set_rng_state(payload["torch_rng_state"])
    run_config = config
    if resume and progress["env_steps"]:
        # fresh episodes after a resume, seeded from the step count so a resume is reproducible
        run_config = ReSkillConfig.from_dict({**config.to_dict(), "seed": config.seed + progress["env_steps"]})

    hl_loss, hl_gae = make_loss(agent.hl_actor, agent.hl_critic, config.hl, keys.HL_ACTION, keys.HL_ACTION_LOG_PROB,
                                ("next", keys.SKILL_LEN) if config.hl_discount == "env_step" else None)
    ll_loss, ll_gae = make_loss(agent.ll_actor, agent.ll_critic, config.ll, keys.RESIDUAL, keys.RESIDUAL_LOG_PROB)
    eval_env = make_skill_env(config, skill_model, agent.residual, config.seed + EVAL_SEED_OFFSET,
                              num_envs=min(config.eval_episodes, config.num_envs))
    log = RunLogger(out, logger, exp_name=f"reskill_{config.task}")
    log.trim("env_steps", progress["env_steps"] if resume else -1)
    horizon = skill_model.horizon
    remaining_skills = max(0, math.ceil((config.env_steps - progress["env_steps"]) / horizon))
    remaining_skills = math.ceil(remaining_skills / config.skills_per_batch) * config.skills_per_batch

    def maybe_evaluate(force: bool = False) -> None:
        if not force and progress["env_steps"] < progress["next_eval"]:
            return
        agent.residual.gate.set_env_steps(progress["env_steps"])
        result = evaluate(eval_env, agent.policy, config.eval_episodes, config.seed + EVAL_SEED_OFFSET)
        row = {"env_steps": progress["env_steps"], **result, "residual_weight": agent.residual.gate.weight(),
               "wall_time_s": round(progress["wall_time_s"], 2)}
        progress["evaluations"].append(row)
        progress["next_eval"] = progress["env_steps"] + config.eval_every
        log.row(row)
        log.scalars({f"eval/{k}": v for k, v in result.items()}, step=progress["env_steps"])

    def checkpoint() -> None:
        save_checkpoint(out / CHECKPOINT, agent, optimizers, config, progress)

    if not resume:
        maybe_evaluate(force=True)  # the untrained policy: the prior's skills, residual nearly off
    bar = tqdm(total=config.env_steps, initial=progress["env_steps"], unit="step", desc=f"reskill {config.task}",
               disable=not progress_bar, dynamic_ncols=True)
    collector = make_collector(run_config, skill_model, agent, remaining_skills) if remaining_skills else None
    started = time.perf_counter() - progress["wall_time_s"]
    try:
        for data in collector or ():
            data = data.reshape(-1, data.shape[-1])  # [workers * num_envs, T]: one row per env
            steps = int(data.get(("next", keys.SKILL_LEN)).sum())
            progress["env_steps"] += steps
            scalars: dict[str, float] = {}

            hl_data = high_level_batch(data)
            with torch.no_grad():
                hl_gae(hl_data)
            scalars.update({f"hl/{k}": v for k, v in ppo_update(hl_loss, optimizers["hl"], hl_data, config.hl).items()})
            if config.residual:
                ll_data = low_level_batch(data)
                with torch.no_grad():
                    ll_gae(ll_data)
                ll_rows = valid_steps(ll_data)
                scalars.update({f"ll/{k}": v for k, v in ppo_update(ll_loss, optimizers["ll"], ll_rows, config.ll).items()})
            agent.residual.gate.set_env_steps(progress["env_steps"])
            collector.update_policy_weights_()
            progress["updates"] += 1
            progress["wall_time_s"] = time.perf_counter() - started

            ended = finished_episodes(data)
            weight = agent.residual.gate.weight()
            unstable = int(data.get(("next", keys.UNSTABLE)).sum())  # episodes cut by a simulator blow-up
            progress["unstable_episodes"] = progress.get("unstable_episodes", 0) + unstable
            scalars.update({"train/residual_weight": weight, "train/skill_reward": float(data.get(("next", "reward")).mean()),
                            "hl/std": float(hl_data.get("scale").mean()), "train/unstable_episodes": unstable})
            if ended["success"].numel():
                scalars.update({"train/success_rate": float(ended["success"].float().mean()),
                                "train/episode_return": float(ended["episode_return"].mean())})
            log.scalars(scalars, step=progress["env_steps"])
            maybe_evaluate()
            last = progress["evaluations"][-1]
            bar.update(steps)
            bar.set_postfix(success=f"{last['success_rate']:.2f}", w=f"{weight:.2f}",
                            train_success=f"{scalars.get('train/success_rate', float('nan')):.2f}")
            if progress["env_steps"] >= progress["next_checkpoint"]:
                checkpoint()
                progress["next_checkpoint"] = progress["env_steps"] + config.checkpoint_every
    finally:
        bar.close()
        if collector is not None:
            collector.shutdown()
        eval_env.close()
    if progress["evaluations"][-1]["env_steps"] != progress["env_steps"]:
        maybe_evaluate(force=True)
    progress["wall_time_s"] = time.perf_counter() - started
    checkpoint()
    log.close()
    rates = [row["success_rate"] for row in progress["evaluations"]]
    summary = {"task": config.task, "env_steps": progress["env_steps"], "final_success_rate": rates[-1],
               "best_success_rate": max(rates), "wall_time_s": round(progress["wall_time_s"], 2),
               "updates": progress["updates"], "workers": config.workers, "seed": config.seed,
               "skills": config.skills, "commit": progress.get("commit"),
               "unstable_episodes": progress.get("unstable_episodes", 0)}
    write_json_atomic(out / SUMMARY, summary)
    return summary
