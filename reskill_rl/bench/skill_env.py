"""Stage ``skill_env``: skill env rollouts (prior inverse, decoder, residual, bookkeeping) in env steps/s.

Three baselines, all measured in the same rounds: the raw step with random actions (the issue's
``env_raw``), and the raw step replaying exactly the actions the skill env executed, once env by
env (each sub-env's whole rollout, then the next's) and once in the skill env's own order (inner
step ``t`` of every sub-env, then ``t + 1``). Skills push the block and make contacts, so the
simulator itself is slower on them than on random actions; the same-actions ratios isolate the
cost of the decoder, the residual and the bookkeeping. Stepping ``N`` simulations in turn is
itself slower than stepping one at a time (each step finds less of its simulation in the core's
caches: 6-8% at 8 sub-envs, measured on this project's 2-core machine), so the interleaved
replay is the bound of any skill env that batches its closed-loop decoder over sub-envs, and
``ratio_same_actions_interleaved`` is what the skill env's own work costs.

Row ``skill_env[skill_transform]``: the general path, :class:`~reskill_rl.agent.skill_transform.SkillTransform`
over ``make_env`` (one env), against ``SkillEnv`` on one env (its ``ratio``), in alternating rounds.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from tensordict import TensorDictBase

from reskill_rl import keys
from reskill_rl.agent.skill_env import flat_state
from reskill_rl.bench.envs import TASK, RawStepper
from reskill_rl.bench.timing import Rates, paired_ratio, result_row, rounds, timed

NUM_ENVS = (8, 1)
"""Sub-envs per skill env; 8 (first, the headline row) is what the trainer uses."""

CHUNK_STEPS = 800
"""Env steps per timed skill-env chunk (all sub-envs), rounded down to whole skills."""

SEED = 0


def make_skill_env(num_envs: int, seed: int = SEED):
    """A ``SkillEnv`` on ``TASK`` with the shipped block skills and a fresh residual policy, built
    as the ``slippery_push`` recipe builds it."""
    from reskill_rl.agent.skill_env import SkillEnv
    from reskill_rl.shipped import load_shipped_skills
    from reskill_rl.training.reskill import Agent
    from reskill_rl.training.reskill_config import ReSkillConfig

    model, _ = load_shipped_skills("block")
    residual = Agent(model, ReSkillConfig.for_task("slippery_push")).residual
    return SkillEnv(TASK, model, residual, num_envs=num_envs, seed=seed)


class SkillReplay:
    """Plain gymnasium envs that repeat a ``SkillEnv``'s episodes: sub-env by sub-env, or with
    ``interleaved`` inner step by inner step across the sub-envs, as the skill env steps them.

    Sub-env ``i`` of a skill env made with ``seed`` is reset with ``seed + i`` the first time and
    then from its own RNG; ``rollout`` resets every sub-env at its start and after each done skill
    but the last, so replaying the same resets and actions repeats the same trajectories.
    """

    def __init__(self, num_envs: int, seed: int = SEED, interleaved: bool = False) -> None:
        self.envs = [gym.make(TASK, disable_env_checker=True) for _ in range(num_envs)]
        self.seed = seed
        self.interleaved = interleaved
        self.first = True
        self.exact = True
        """Whether every replay so far ended in the skill env's own last state."""

    def __call__(self, rollout: TensorDictBase) -> tuple[int, float]:
        """Replay a rollout of batch ``[N, K]`` (``K`` skills); returns (env steps, seconds)."""
        inner = rollout["next", keys.INNER]
        actions = inner[keys.ACTION].numpy()  # [N, K, H, A]
        valid = inner[keys.VALID][..., 0].numpy()  # [N, K, H]
        done = rollout["next", "done"][..., 0].numpy()  # [N, K]
        if self.interleaved:
            last_states, seconds = timed(lambda: self._replay_interleaved(actions, valid, done))
        else:
            last_states, seconds = timed(
                lambda: [self._replay_env(i, actions[i], valid[i], done[i]) for i in range(len(self.envs))]
            )
        self.first = False
        expected = rollout["next", keys.STATE][:, -1].numpy()
        self.exact &= bool(np.allclose(np.stack(last_states), expected, atol=1e-5))
        return int(valid.sum()), seconds

    def _replay_env(self, i: int, actions: np.ndarray, valid: np.ndarray, done: np.ndarray) -> np.ndarray:
        """Sub-env ``i``'s part: ``actions [K, H, A]`` where ``valid [K, H]``; its last flat state ``[S]``."""
        env = self.envs[i]
        obs, _ = env.reset(seed=self.seed + i if self.first else None)
        for k in range(len(actions)):
            for action in actions[k][valid[k]]:
                obs, *_ = env.step(action)
            if done[k] and k < len(actions) - 1:
                obs, _ = env.reset()
        return flat_state(obs)

    def _replay_interleaved(self, actions: np.ndarray, valid: np.ndarray, done: np.ndarray) -> list[np.ndarray]:
        """Every sub-env's part in the skill env's order (``actions [N, K, H, A]``, ``valid [N, K, H]``,
        ``done [N, K]``): per skill, inner step ``t`` of each sub-env in turn; each sub-env's last flat state."""
        obs = [env.reset(seed=self.seed + i if self.first else None)[0] for i, env in enumerate(self.envs)]
        for k in range(actions.shape[1]):
            for t in range(actions.shape[2]):
                for i, env in enumerate(self.envs):
                    if valid[i, k, t]:
                        obs[i] = env.step(actions[i, k, t])[0]
            for i, env in enumerate(self.envs):
                if done[i, k] and k < actions.shape[1] - 1:
                    obs[i] = env.reset()[0]
        return [flat_state(o) for o in obs]


def bench_skill_env(budget_s: float, min_rounds: int = 3, num_envs: tuple[int, ...] = NUM_ENVS) -> dict[str, dict]:
    """Rows ``skill_env`` (the first of ``num_envs``) and ``skill_env[num_envs=n]`` (the others),
    each given an equal share of ``budget_s``."""
    rows = {}
    share = budget_s / (len(num_envs) + 1)
    for index, n in enumerate(num_envs):
        name = "skill_env" if index == 0 else f"skill_env[num_envs={n}]"
        rows[name] = measure_skill_env(share, n, min_rounds)
    rows["skill_env[skill_transform]"] = measure_skill_transform(share, min_rounds)
    return rows


def measure_skill_transform(budget_s: float, min_rounds: int = 3) -> dict:
    """Rollouts of random ``g`` on ``SkillTransform`` over ``make_env(TASK)`` and on a one-env
    ``SkillEnv`` (the same skill model and residual), alternating, counted in inner env steps."""
    from reskill_rl.agent.skill_transform import skill_transform_env

    fast = make_skill_env(1)
    general = skill_transform_env(TASK, fast.skill_model, fast.residual, seed=SEED)
    skills = max(1, CHUNK_STEPS // fast.horizon)

    def rollout(env) -> tuple[int, float]:
        td, seconds = timed(lambda: env.rollout(skills, break_when_any_done=False))
        return int(td["next", keys.SKILL_LEN].sum()), seconds

    rollout(general), rollout(fast)  # warm-up
    subject, baseline = Rates(), Rates()
    for _ in rounds(budget_s, min_rounds):
        subject.add(*rollout(general))
        baseline.add(*rollout(fast))
    general.close()
    fast.close()
    return result_row(subject, baseline, "SkillEnv (1 env)", num_envs=1, skills_per_chunk=skills)


def measure_skill_env(budget_s: float, num_envs: int, min_rounds: int = 3) -> dict:
    """Rollouts of random ``g`` (sampled from the action spec) on a ``num_envs`` skill env, counted
    in inner env steps, alternating with the raw step on random actions and on the same actions
    (replayed env by env, and interleaved as the skill env steps them)."""
    env = make_skill_env(num_envs)
    replay, interleaved, raw = SkillReplay(num_envs), SkillReplay(num_envs, interleaved=True), RawStepper(TASK)
    skills = max(1, CHUNK_STEPS // (env.horizon * num_envs))

    def rollout() -> tuple[TensorDictBase, int, float]:
        before = env.env_steps
        td, seconds = timed(lambda: env.rollout(skills, break_when_any_done=False))
        return td, env.env_steps - before, seconds

    td, _, _ = rollout()  # warm-up, replayed too so that the replay stays in step
    replay(td), interleaved(td), raw()
    subject, same, same_interleaved, random = Rates(), Rates(), Rates(), Rates()
    for _ in rounds(budget_s, min_rounds):
        td, steps, seconds = rollout()
        subject.add(steps, seconds)
        same.add(*replay(td))
        same_interleaved.add(*interleaved(td))
        random.add(steps, raw(steps))
    env.close()
    return result_row(
        subject,
        random,
        "env_raw (random actions)",
        num_envs=num_envs,
        skills_per_chunk=skills,
        same_actions_steps_per_s=same.median,
        ratio_same_actions=paired_ratio(subject, same),
        same_actions_interleaved_steps_per_s=same_interleaved.median,
        ratio_same_actions_interleaved=paired_ratio(subject, same_interleaved),
        replay_exact=replay.exact and interleaved.exact,
    )
