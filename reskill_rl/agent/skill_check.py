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
from reskill_rl.agent.episodes import finished_episodes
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
def prior_success(
    skill_model: SkillModel,
    env_id: str,
    *,
    episodes: int = 32,
    latent_std: float = 0.0,
    seed: int = 0,
    num_envs: int = 8,
    **overrides: Any,
) -> dict[str, float]:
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


@torch.no_grad()
def encoded_success(
    skill_model: SkillModel, env_id: str, controller, *, episodes: int = 20, seed: int = 0
) -> dict[str, float]:
    """The decoder alone, closed loop, given the latent its controller's own skill encodes to.

    Every ``H`` steps the simulator state is saved, ``controller`` (a reactive
    :class:`~reskill_rl.controllers.Controller` of the env's layout) acts ``H`` steps on the raw
    env, those states and actions are encoded (posterior mean), the state is restored, and the
    decoder runs the skill. Where :func:`prior_success` is low and this is high, the prior picks
    poor skills; where both are low, the decoder does not reproduce its data away from the
    recorded states. For envs whose whole state is the MuJoCo state (the collection envs).

    Returns ``success_rate`` and ``reconstruction_mse``: the decoder's MSE against the
    controller's actions on the looked-ahead windows, i.e. on the states closed-loop decoding reaches.
    """
    import gymnasium as gym
    import mujoco
    import numpy as np

    from reskill_rl.data.episodes import flat_state

    env = gym.make(env_id, disable_env_checker=True)
    sim = env.unwrapped
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    snapshot = np.empty(mujoco.mj_stateSize(sim.model, spec))
    horizon, successes, errors = skill_model.horizon, [], []
    skill_model.eval()
    as_tensor = lambda array: torch.as_tensor(np.asarray(array), dtype=torch.float32)  # noqa: E731
    try:
        for episode in range(episodes):
            obs, _ = env.reset(seed=seed + episode)
            done = success = False
            while not done:
                mujoco.mj_getState(sim.model, sim.data, snapshot, spec)
                states, actions, look = [], [], obs
                for _ in range(horizon):
                    states.append(flat_state(look))
                    actions.append(np.clip(controller(states[-1]), -1.0, 1.0))
                    look, *_ = sim.step(actions[-1])
                mujoco.mj_setState(sim.model, sim.data, snapshot, spec)
                mujoco.mj_forward(sim.model, sim.data)
                window_states, window_actions = as_tensor(states), as_tensor(actions)
                z, _ = skill_model.encoder(window_states[None], window_actions[None])
                decoded = skill_model.decoder(z.expand(horizon, -1), window_states)
                errors.append(float(((decoded - window_actions) ** 2).mean()))
                for _ in range(horizon):
                    action = skill_model.decoder(z, as_tensor(flat_state(obs))[None])[0].numpy()
                    obs, _, terminated, truncated, info = env.step(action)
                    success, done = bool(info["is_success"]), terminated or truncated
                    if done:
                        break
            successes.append(success)
    finally:
        env.close()
    return {"success_rate": float(np.mean(successes)), "reconstruction_mse": float(np.mean(errors))}
