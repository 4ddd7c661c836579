"""How well a skill model's prior solves a task on its own, closed loop: chained skills, no residual.

Reconstruction error measures one window of true states; what RL starts from is the decoder
driven by the states it produces itself, skill after skill, with the skill picked by the prior.
:func:`prior_success` measures that: every ``H`` steps the high-level action is ``g = 0`` (the
prior's mode at the skill's first state; ``latent_std = 0``) or ``g ~ N(0, latent_std^2 I)``
(the prior's samples at ``latent_std = 1``, the untrained high level's at its initial std), the
decoder acts for ``H`` steps, and the episode's ``is_success`` at its last step is counted.

On a model's own collection env this is the skill model's closed-loop counterpart of the
scripted controller's success rate: a model far below its controller reproduces single windows
but not the behaviour, and a task built on it starts from nothing to reinforce.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from reskill_rl import keys
from reskill_rl.agent.batches import finished_episodes
from reskill_rl.agent.skill_env import SkillEnv
from reskill_rl.modules import SkillModel


class PriorLatentPolicy(TensorDictModuleBase):
    """Writes ``g`` ``[N, Z]``: zeros (``latent_std = 0``) or ``N(0, latent_std^2 I)`` draws from
    its own seeded generator, whatever the state."""

    in_keys = [keys.STATE]
    out_keys = [keys.HL_ACTION]

    def __init__(self, z_dim: int, latent_std: float = 0.0, seed: int = 0) -> None:
        super().__init__()
        if latent_std < 0:
            raise ValueError(f"latent_std must be >= 0, got {latent_std}")
        self.z_dim, self.latent_std = int(z_dim), float(latent_std)
        self.generator = torch.Generator().manual_seed(seed)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        shape = (*tensordict.batch_size, self.z_dim)
        g = torch.randn(shape, generator=self.generator) * self.latent_std if self.latent_std else torch.zeros(shape)
        tensordict.set(keys.HL_ACTION, g)
        return tensordict


@torch.no_grad()
def prior_success(skill_model: SkillModel, env_id: str, *, episodes: int = 32, latent_std: float = 0.0,
                  seed: int = 0, num_envs: int = 8, **overrides: Any) -> dict[str, float]:
    """Success rate and mean return of ``episodes`` episodes of ``env_id`` (seeded ``seed + i``)
    driven by ``skill_model``'s decoder with skills picked as the module docstring says.

    ``overrides`` go to the env (``horizon`` and task parameters, as for
    :func:`reskill_rl.envs.make_env`). The model is put in eval mode and left there.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    env = SkillEnv(env_id, skill_model, None, num_envs=min(num_envs, episodes), seed=seed, **overrides)
    policy = PriorLatentPolicy(skill_model.z_dim, latent_std, seed)
    skills_per_episode = math.ceil(env.episode_steps / env.horizon)
    successes, returns = [], []
    try:
        for start in range(0, episodes, env.num_envs):
            env.set_seed(seed + start)
            ended = finished_episodes(env.rollout(skills_per_episode, policy, break_when_any_done=False))
            successes.append(ended["success"].float())
            returns.append(ended["episode_return"])
    finally:
        env.close()
    success, ret = torch.cat(successes)[:episodes], torch.cat(returns)[:episodes]
    return {"success_rate": float(success.mean()), "episode_return": float(ret.mean())}
