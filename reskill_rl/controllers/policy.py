"""A scripted controller as a TorchRL policy, with fresh Perlin noise per trajectory."""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from reskill_rl import keys
from reskill_rl.controllers.base import Controller
from reskill_rl.controllers.noise import PerlinNoise, PerlinNoiseConfig


class ControllerPolicy(TensorDictModuleBase):
    """Reads ``"state"`` ``[*B, S]`` and writes ``"action"`` ``[*B, A]``, clipped to ``[-1, 1]``: ``A``
    is the controller's action size (4 on Fetch, 9 on Franka Kitchen).

    With ``noise`` set, each env of the batch gets a fresh :class:`PerlinNoise` whenever its
    ``"is_init"`` flag is set (TorchRL's :class:`~torchrl.envs.InitTracker`, which
    :func:`reskill_rl.envs.make_env` adds), read at ``"step_count"`` and added to the first three
    action entries (Fetch's dx, dy, dz; the kitchen arm's first three joints), as the data
    collection adds it (:func:`reskill_rl.data.episodes.run_episode`).
    A controller is plain numpy, so this loops over the batch; the data collection of
    :mod:`reskill_rl.data.collect` calls controllers directly and skips the TensorDict layer.

    Example:
        >>> env = make_env("reskill/FetchBlockSkills-v0", seed=0)
        >>> rollout = env.rollout(50, ControllerPolicy(PushController()))
    """

    in_keys = [keys.STATE, "is_init", keys.STEP_COUNT]
    out_keys = ["action"]

    def __init__(
        self, controller: Controller, noise: PerlinNoiseConfig | None = None, seed: int = 0, horizon: int = 1000
    ):
        super().__init__()
        self.controller = controller
        self.noise = noise
        self.horizon = horizon
        self._rng = np.random.default_rng(seed)
        self._noises: dict[int, PerlinNoise] = {}

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        states = tensordict.get(keys.STATE)
        flat_states = states.reshape(-1, states.shape[-1]).cpu().numpy()
        actions = np.stack([self.controller(state) for state in flat_states])
        if self.noise is not None:
            is_init = tensordict.get("is_init").reshape(-1).cpu().numpy()
            steps = tensordict.get(keys.STEP_COUNT).reshape(-1).cpu().numpy()
            for i in range(len(actions)):
                if is_init[i] or i not in self._noises:
                    self._noises[i] = PerlinNoise(self.horizon, self._rng, self.noise)
                actions[i, :3] += self._noises[i].values[min(int(steps[i]), self.horizon - 1)]
        actions = torch.as_tensor(np.clip(actions, -1.0, 1.0), dtype=torch.float32, device=states.device)
        tensordict.set("action", actions.reshape(*states.shape[:-1], actions.shape[-1]))
        return tensordict
