"""Evaluating a policy on seeded episodes: the periodic evaluations, the final one, and their seeds.

Every recipe evaluates its deterministic policy on ``eval_episodes`` episodes seeded
``seed + EVAL_SEED_OFFSET + i`` when due (:class:`~reskill_rl.training.runs.RunFolder`), and once
more at the end on ``final_eval_episodes`` episodes seeded apart from those and from training's
(:func:`final_evaluation`), which ``summary.json`` records and ``reskill compare`` ranks methods by.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from reskill_rl.agent.episodes import finished_episodes

EVAL_SEED_OFFSET = 1_000_003
"""Evaluation episodes are seeded ``seed + EVAL_SEED_OFFSET + i``, apart from training's."""
FINAL_EVAL_SEED_OFFSET = 1_000_000_007
"""The final evaluation's episodes are seeded ``seed + FINAL_EVAL_SEED_OFFSET + i`` (:func:`final_evaluation`):
above every training seed (``seed + env_steps`` after a resume, ``+ 1000 * rank`` per collector
worker, ``+ i`` per sub-env: under 10^8 for any budget this project runs) and the periodic
evaluations' (``seed + EVAL_SEED_OFFSET + i``), and within int32 for seeds below 10^9."""
FINAL_EVAL = "final_eval"
"""The key of ``summary.json`` that holds the final evaluation."""


@torch.no_grad()
def evaluate_episodes(
    env: EnvBase,
    policy: Callable,
    episodes: int,
    seed: int,
    steps: int,
    exploration: ExplorationType = ExplorationType.DETERMINISTIC,
) -> dict[str, float]:
    """The deterministic policy (each distribution's mode; ``exploration=ExplorationType.RANDOM``:
    the exploring policy, sampling as in training) on ``episodes`` episodes of ``steps``
    env calls (env steps for a task env, skills for a skill env), ``n = env.batch_size.numel()``
    at a time, round ``k`` seeded ``seed + k * n`` (episode ``i`` is seeded ``seed + i``): success
    rate (``is_success`` at each episode's last step) and mean episode return."""
    successes, returns = [], []
    n = env.batch_size.numel()
    for r in range(math.ceil(episodes / n)):
        env.set_seed(seed + r * n)
        with set_exploration_type(exploration):
            rollout = env.rollout(steps, policy, break_when_any_done=False)
        ended = finished_episodes(rollout)
        successes.append(ended["success"].float())
        returns.append(ended["episode_return"])
    success, ret = torch.cat(successes)[:episodes], torch.cat(returns)[:episodes]
    return {"success_rate": float(success.mean()), "episode_return": float(ret.mean())}


Evaluator = Callable[[int, int, ExplorationType], dict[str, float]]
"""A trained run's evaluation, ``(episodes, seed, exploration) -> {"success_rate", "episode_return"}``
on episodes seeded ``seed + i`` (:func:`evaluate_episodes`), in envs it makes and closes; each
baseline recipe's ``evaluator(config, agent_state)`` builds one from a checkpoint (``reskill evaluate``)."""


EvaluatorFactory = Callable[[Any, dict[str, Any]], Evaluator]
"""A recipe's ``evaluator(config, agent_state) -> Evaluator``: its trained agent's evaluation, built
from the agent's ``state_dict`` (a checkpoint's ``"agent"``)."""


def final_evaluation(
    evaluator: EvaluatorFactory, config: Any, agent_state: dict[str, Any], env_steps: int, episodes: int
) -> dict[str, Any]:
    """The final evaluation of a trained agent (``agent_state``, at ``env_steps``): its deterministic
    policy on ``episodes`` episodes seeded ``config.seed + FINAL_EVAL_SEED_OFFSET + i``, apart from
    training's and the periodic evaluations' seeds; ``summary.json``'s ``final_eval``, ``{episodes,
    success_rate, stderr, episode_return, seed, env_steps}``, ``stderr = sqrt(p (1 - p) / n)`` the
    binomial standard error and ``seed`` the first episode's. Torch's RNG (building the agent draws
    initial weights) is forked, so the caller's stream is untouched, and one torch thread computes
    it, so a run's own and ``reskill evaluate --final``'s give the same numbers."""
    if not isinstance(episodes, int) or isinstance(episodes, bool) or episodes < 1:
        raise ValueError(f"the final evaluation needs an integer >= 1 of episodes, got {episodes!r}")
    first = config.seed + FINAL_EVAL_SEED_OFFSET
    threads = torch.get_num_threads()
    with torch.random.fork_rng(devices=[]):
        torch.set_num_threads(1)
        try:
            result = evaluator(config, agent_state)(episodes, first, ExplorationType.DETERMINISTIC)
        finally:
            torch.set_num_threads(threads)
    rate = round(result["success_rate"] * episodes) / episodes  # a count over n, not float32's rounding of it
    return {
        "episodes": episodes,
        "success_rate": rate,
        "stderr": math.sqrt(rate * (1.0 - rate) / episodes),
        "episode_return": result["episode_return"],
        "seed": first,
        "env_steps": int(env_steps),
    }


def eval_batch_size(episodes: int, num_envs: int) -> int:
    """Sub-envs for an evaluation of ``episodes`` episodes with at most ``num_envs`` at once: as
    many rounds as ``num_envs`` needs, with no more sub-envs than they fill (20 episodes on 8
    sub-envs: 3 rounds of 7, not of 8, which would simulate 4 episodes only to drop them).
    Episode ``i`` is seeded ``seed + i`` either way."""
    rounds = math.ceil(episodes / num_envs)
    return math.ceil(episodes / rounds)
