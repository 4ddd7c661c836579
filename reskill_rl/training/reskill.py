"""ReSkill's building blocks: the agent, the skill env, the collector, the two rates' batches,
evaluation and loading.

The recipe (``recipes/reskill.py``) composes them and runs the loop; evaluation, video, the
benchmarks and SPiRL's recipe use them too. Read it like TorchRL's ``sota-implementations/ppo``
``utils_mujoco.py``: ``make_*`` functions build the pieces from a
:class:`~reskill_rl.training.reskill_config.ReSkillConfig`.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import math
import warnings
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.collectors import Collector, MultiAsyncCollector, MultiSyncCollector
from torchrl.envs.utils import ExplorationType
from torchrl.modules import ValueOperator

from reskill_rl import keys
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
from reskill_rl.envs.registration import check_env_overrides, env_class
from reskill_rl.modules import SkillModel, check_state_size, load_skill_model
from reskill_rl.shipped import resolve_skills
from reskill_rl.training.checkpoints import has_checkpoint, read_checkpoint
from reskill_rl.training.config import PPOConfig
from reskill_rl.training.evaluation import EVAL_SEED_OFFSET, Evaluator, eval_batch_size, evaluate_episodes
from reskill_rl.training.ppo import make_optimizer
from reskill_rl.training.reskill_config import ReSkillConfig

__all__ = [
    "MIN_RESIDUAL_WEIGHT_TO_LEARN",
    "Agent",
    "check_inputs",
    "evaluate",
    "evaluator",
    "high_level_batch",
    "load_agent",
    "low_level_batch",
    "make_collector",
    "make_eval_env",
    "make_optimizers",
    "make_skill_env",
    "record_episode",
    "valid_steps",
]


# -- building blocks ------------------------------------------------------------------------------
def skills_path(config: ReSkillConfig) -> Path:
    """The configured skill checkpoint (a shipped name or a path), or the default shipped model
    of the task's family."""
    return resolve_skills(config.skills, config.env_id)


MIN_RESIDUAL_WEIGHT_TO_LEARN = 0.01
"""The residual's PPO update skips a batch collected with the gate below this: its actions then
moved the executed ones by under 1% of their size, so the returns barely depend on them and the
gradient is noise (the reference trains on it, ``docs/reference_differences.md`` section 8, item
6). The paper's gate starts at 0.047, so only later gates (``recipes/late_gate.yaml``) skip any."""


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
        self.ll_critic = ValueOperator(
            StateMLP(norm, z_dim + a_dim, 1, ll.hidden, ll.activation), in_keys=RESIDUAL_IN_KEYS
        )
        self.policy = ReSkillPolicy(self.hl_actor, self.residual)


def make_skill_env(
    config: ReSkillConfig,
    skill_model: SkillModel,
    residual: ResidualPolicy | None,
    seed: int,
    num_envs: int | None = None,
    **env_kwargs: Any,
) -> SkillEnv:
    """The task's skill env; ``env_kwargs`` go to :class:`SkillEnv` (``record_frames``, ``frame_size``)."""
    return SkillEnv(
        config.env_id,
        skill_model,
        residual,
        num_envs=num_envs or config.num_envs,
        seed=seed,
        use_prior=config.prior,
        **env_kwargs,
        **config.env,
    )


def make_collector(
    config: ReSkillConfig,
    skill_model: SkillModel,
    agent: Agent,
    total_skills: int,
    session: contextlib.ExitStack | None = None,
):
    """One collector over the skill env, for ``total_skills`` skills: in this process
    (``workers == 1``, ``collector="sync"``), else ``workers`` processes of TorchRL's
    ``MultiSyncCollector`` (``"sync"``: every batch holds each worker's share, collected after the
    last update) or ``MultiAsyncCollector`` (``"async"``: each batch is one worker's, which collects
    its next batch while the trainer updates on it), or with ``backend="ray"`` ``RayCollector``
    actors, ``session`` holding the Ray connection (``RAY_ADDRESS``, else a local Ray) until it is
    closed (``None``: the caller has connected Ray). Workers read the residual from the synced
    policy (:class:`~reskill_rl.agent.policy.ReSkillPolicy`; docs/agent.md, "Weights in the workers")."""
    if config.backend == "ray":
        if session is not None:
            from reskill_rl.ray_backend import connect

            session.enter_context(connect())
        return _ray_collector(config, skill_model, agent, total_skills)
    common = dict(
        frames_per_batch=config.skills_per_batch, total_frames=total_skills, auto_register_policy_transforms=False
    )
    if config.workers == 1 and config.collector == "sync":
        env = make_skill_env(config, skill_model, agent.residual, config.seed)
        return Collector(env, agent.policy, **common)
    factories = [
        functools.partial(_worker_env, config, skill_model, config.seed + 1000 * rank) for rank in range(config.workers)
    ]
    if config.collector == "async":
        return MultiAsyncCollector(factories, agent.policy, **common)
    return MultiSyncCollector(factories, agent.policy, **common)


def _ray_collector(config: ReSkillConfig, skill_model: SkillModel, agent: Agent, total_skills: int):
    """TorchRL's ``RayCollector``: ``workers`` remote ``Collector`` actors (one CPU each), each over
    a skill env seeded as the local workers' are; synchronous. Ray must be connected
    (:func:`reskill_rl.ray_backend.connect`). Weights travel through TorchRL's ``RayWeightUpdater``
    (the object store), not the default ``RayWeightSyncScheme``, whose 60 s Gloo rendezvous fails on
    a loaded machine (docs/scaling.md, "Training")."""
    from torchrl.collectors.distributed import RayCollector
    from torchrl.collectors.weight_update import RayWeightUpdater

    factories = [
        functools.partial(_worker_env, config, skill_model, config.seed + 1000 * rank) for rank in range(config.workers)
    ]
    collector = RayCollector(
        factories,
        agent.policy,
        frames_per_batch=config.skills_per_batch,
        total_frames=total_skills,
        sync=True,
        num_collectors=config.workers,
        collector_class=Collector,
        collector_kwargs=[{"auto_register_policy_transforms": False} for _ in factories],
        remote_configs={"num_cpus": 1},
        weight_sync_schemes={},
    )
    # the actors exist only now: the updater is set on the built collector (weight_sync_schemes={}: no scheme)
    collector.weight_updater = RayWeightUpdater(
        policy_weights=collector.policy_weights, remote_collectors=collector.remote_collectors
    )
    warnings.filterwarnings(
        "ignore", message="RayCollector iteration started before weight synchronization", category=UserWarning
    )  # said of schemes only; the updater has sent the weights below
    collector.update_policy_weights_()  # a resumed run's weights reach the workers before the first batch
    return collector


def make_eval_env(config: ReSkillConfig, skill_model: SkillModel, residual: ResidualPolicy) -> tuple[SkillEnv, int]:
    """The periodic evaluations' skill env and the seed of their first episode (``seed +
    EVAL_SEED_OFFSET``, apart from training's): as many sub-envs as ``eval_episodes`` fill in
    rounds of at most ``num_envs`` (:func:`~reskill_rl.training.evaluation.eval_batch_size`)."""
    seed = config.seed + EVAL_SEED_OFFSET
    num_envs = eval_batch_size(config.eval_episodes, config.num_envs)
    return make_skill_env(config, skill_model, residual, seed, num_envs=num_envs), seed


def _worker_env(config: ReSkillConfig, skill_model: SkillModel, seed: int) -> SkillEnv:
    """A collector worker's env. One torch thread: two threads per process spin against the other
    workers on a small machine (a 40x slowdown was measured on 2 cores)."""
    torch.set_num_threads(1)
    return make_skill_env(config, skill_model, None, seed)


# -- the two rates' batches: one row per skill, one row per inner step -----------------------------
_NEXT_FROM_INNER = {
    keys.STATE: keys.NEXT_STATE,
    keys.SKILL_Z: keys.SKILL_Z,
    keys.DECODED_ACTION: keys.NEXT_DECODED_ACTION,
}
_STEP_KEYS = ("reward", "done", "terminated", "truncated", keys.SUCCESS)


def high_level_batch(data: TensorDictBase) -> TensorDictBase:
    """The rollout without its inner steps: batch ``[N, T]`` (env, skill), the high-level
    transitions ``(state, g, g_log_prob) -> next (state, reward, done, skill_len)``."""
    return data.exclude(keys.INNER, ("next", keys.INNER))


def low_level_batch(data: TensorDictBase) -> TensorDictBase:
    """The inner steps as residual-policy transitions, batch ``[..., T * H]``, time contiguous per env.

    Root: ``state``, ``z``, ``decoded_action`` (the residual's input), ``residual``,
    ``residual_log_prob``, ``residual_weight``, ``valid``. ``"next"``: the next input (next
    state, same ``z``, the decoder's action there), ``reward``, ``done``, ``terminated``,
    ``truncated``, ``is_success``. Steps never taken have ``done = True``, so GAE run on this
    batch never carries a value across them; drop them afterwards with :func:`valid_steps`.
    """
    inner = data.get(("next", keys.INNER))
    *lead, t, h = inner.shape
    shape = [*lead, t * h]
    inner = inner.reshape(shape)
    root = {
        key: inner.get(key)
        for key in (
            keys.STATE,
            keys.SKILL_Z,
            keys.DECODED_ACTION,
            keys.RESIDUAL,
            keys.RESIDUAL_LOG_PROB,
            keys.RESIDUAL_WEIGHT,
            keys.VALID,
        )
    }
    nxt = {key: inner.get(source) for key, source in _NEXT_FROM_INNER.items()}
    nxt.update({key: inner.get(key) for key in _STEP_KEYS})
    return TensorDict({**root, "next": TensorDict(nxt, batch_size=shape)}, batch_size=shape)


def valid_steps(batch: TensorDictBase) -> TensorDictBase:
    """The rows of a :func:`low_level_batch` that were taken, flattened: batch ``[M]``."""
    flat = batch.reshape(-1)
    return flat[flat.get(keys.VALID).reshape(-1)]


# -- evaluation -----------------------------------------------------------------------------------
def evaluate(
    env: SkillEnv,
    policy: ReSkillPolicy,
    episodes: int,
    seed: int,
    exploration: ExplorationType = ExplorationType.DETERMINISTIC,
) -> dict[str, float]:
    """Deterministic policy (``g`` and the residual at their means, the gate as it is now; or
    sampled, ``exploration=ExplorationType.RANDOM``) on ``episodes`` episodes seeded ``seed + i``:
    success rate (``is_success`` at the episode's last step) and mean episode return
    (:func:`~reskill_rl.training.evaluation.evaluate_episodes`)."""
    return evaluate_episodes(env, policy, episodes, seed, math.ceil(env.episode_steps / env.horizon), exploration)


def evaluator(config: ReSkillConfig, agent_state: dict[str, Any]) -> Evaluator:
    """The :data:`~reskill_rl.training.evaluation.Evaluator` of a checkpoint's agent (``agent_state``, its
    gate at the saved step count): its episodes in the task's skill env, ``config.num_envs`` at most
    at once, as training evaluates them (a run's final evaluation, ``reskill evaluate --final``)."""
    skill_model, _ = load_skill_model(skills_path(config))
    agent = Agent(skill_model, config)
    agent.load_state_dict(agent_state)

    def run_evaluation(episodes: int, seed: int, exploration: ExplorationType) -> dict[str, float]:
        env = make_skill_env(
            config, skill_model, agent.residual, seed, num_envs=eval_batch_size(episodes, config.num_envs)
        )
        try:
            return evaluate(env, agent.policy, episodes, seed, exploration)
        finally:
            env.close()

    return run_evaluation


@torch.no_grad()
def record_episode(agent: Agent, skill_model: SkillModel, config: ReSkillConfig, seed: int, frame_size: int = 320):
    """Frames (uint8 ``[frame_size, frame_size, 3]``) of one deterministic episode seeded ``seed``,
    and whether it succeeded."""
    env = make_skill_env(
        config, skill_model, agent.residual, seed, num_envs=1, record_frames=True, frame_size=frame_size
    )
    try:
        result = evaluate(env, agent.policy, 1, seed)
        return env.frames, bool(result["success_rate"])
    finally:
        env.close()


# -- checkpoints ----------------------------------------------------------------------------------
def make_optimizers(agent: Agent, config: ReSkillConfig) -> dict[str, torch.optim.Optimizer]:
    """Adam for each level's actor and critic (:func:`~reskill_rl.training.ppo.make_optimizer`),
    keyed as the checkpoint stores them."""
    return {
        "hl": make_optimizer(agent.hl_actor, agent.hl_critic, config.hl),
        "ll": make_optimizer(agent.ll_actor, agent.ll_critic, config.ll),
    }


def load_agent(run_dir: str | Path) -> tuple[Agent, SkillModel, ReSkillConfig, dict[str, Any]]:
    """The agent of a run folder's last checkpoint: ``(agent, skill_model, config, progress)``."""
    if not has_checkpoint(Path(run_dir)):
        raise FileNotFoundError(
            f"no ReSkill checkpoint in {run_dir}: train one with `reskill train --task TASK --out {run_dir}` "
            "(a run writes its first at checkpoint_every env steps)"
        )
    payload = read_checkpoint(run_dir)
    config = ReSkillConfig.from_dict(payload["config"], source=str(run_dir))
    skill_model, _ = load_skill_model(skills_path(config))
    agent = Agent(skill_model, config)
    agent.load_state_dict(payload["agent"])
    return agent, skill_model, config, payload["progress"]


def check_inputs(config: ReSkillConfig) -> SkillModel:
    """The run's skill model, after checking everything a run reads before it writes anything:
    the task overrides (:func:`~reskill_rl.envs.registration.check_env_overrides`), the skill
    checkpoint (readable, a skill model of the task's state size) and, for the Ray backend, that
    Ray is installed. SPiRL's runs check theirs so too.

    Raises:
        FileNotFoundError, SkillCheckpointError, ValueError, TypeError, ImportError: naming the bad input.
    """
    check_env_overrides(config.env_id, config.env)
    if getattr(config, "backend", "local") == "ray":
        from reskill_rl.ray_backend import import_ray

        import_ray()
    skill_model, _ = load_skill_model(skills_path(config))
    check_state_size(skill_model, env_class(config.env_id).layout.state_dim, f"{config.task} ({config.env_id})")
    return skill_model
