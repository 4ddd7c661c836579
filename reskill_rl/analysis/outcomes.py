"""How a policy's episodes end, in the task's own words: the success rate says how many fail, this
says how.

Each task env names the final state of an episode (``FetchTaskEnv.outcome``: ``"solved"`` or
``"not solved"``, and Pyramid Stack's ways of failing: held on the blue block, off its centre,
held in the air, ...). :func:`episode_outcomes` runs the deterministic policy on the seeded
episodes :func:`~reskill_rl.training.reskill.evaluate` runs, so the two agree on which succeed,
and asks each sub-env at its episode's last step; it also sums the rewards, so one pass gives
``evaluate``'s numbers too. It steps the skill env skill by skill with
``env.step`` because TorchRL's ``rollout`` resets a finished sub-env before its final state
could be read.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from reskill_rl import keys
from reskill_rl.agent.skill_env import SkillEnv


@dataclass(frozen=True)
class EpisodeEnds:
    """How ``E`` episodes ended: ``outcomes`` (the task's words, in episode order), ``success``
    (bool ``[E]``, the success test at the last step) and ``returns`` (``[E]``, summed reward)."""

    outcomes: list[str]
    success: torch.Tensor
    returns: torch.Tensor

    def summary(self) -> dict[str, float]:
        """``success_rate`` and mean ``episode_return``: the numbers ``evaluate`` reports."""
        return {"success_rate": float(self.success.float().mean()), "episode_return": float(self.returns.mean())}


@torch.no_grad()
def episode_outcomes(
    env: SkillEnv,
    policy: TensorDictModuleBase,
    episodes: int,
    seed: int,
    exploration: ExplorationType = ExplorationType.DETERMINISTIC,
) -> EpisodeEnds:
    """How each of ``episodes`` deterministic episodes (``exploration=ExplorationType.RANDOM``: of
    the sampling policy) seeded ``seed + i`` ended, in order.

    ``env`` must run fixed-length episodes (every task here does: they end at the time limit);
    its sub-envs play episodes ``seed + r * num_envs + i`` in round ``r``, as in ``evaluate``.
    """
    skills_per_episode = math.ceil(env.episode_steps / env.horizon)
    outcomes: list[str] = []
    successes, returns = [], []
    for r in range(math.ceil(episodes / env.num_envs)):
        env.set_seed(seed + r * env.num_envs)
        tensordict = env.reset()
        episode_return = torch.zeros(env.num_envs)
        with set_exploration_type(exploration):
            for _ in range(skills_per_episode):
                stepped = env.step(policy(tensordict))
                episode_return += stepped.get(("next", "reward")).reshape(-1)
                tensordict = step_mdp(stepped)
        outcomes.extend(sub_env.unwrapped.outcome() for sub_env in env.envs)
        successes.append(stepped.get(("next", keys.SUCCESS)).reshape(-1))
        returns.append(episode_return)
    return EpisodeEnds(outcomes[:episodes], torch.cat(successes)[:episodes], torch.cat(returns)[:episodes])


def outcome_table(outcomes: list[str]) -> str:
    """``outcome: count (share)`` lines, the most frequent first."""
    counts = Counter(outcomes)
    return "\n".join(f"  {name}: {count} ({count / len(outcomes):.0%})" for name, count in counts.most_common())
