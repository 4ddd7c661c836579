"""``make_env``: a reskill task as a TorchRL env (TorchRL's ``GymWrapper`` plus standard transforms)."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch
from torchrl.data import Categorical, Composite
from torchrl.envs import (
    Compose,
    GymWrapper,
    InitTracker,
    RewardSum,
    StepCounter,
    TransformedEnv,
)
from torchrl.envs.libs.gym import default_info_dict_reader

from reskill_rl import keys
from reskill_rl.envs.params import HORIZON, resolve
from reskill_rl.envs.registration import TASKS, env_class, register_envs


def make_env(
    env_id: str,
    *,
    seed: int | None = None,
    device: str | torch.device | None = None,
    from_pixels: bool = False,
    **overrides: Any,
) -> TransformedEnv:
    """Make the TorchRL env of a registered reskill task.

    The env is TorchRL's :class:`~torchrl.envs.GymWrapper` over ``gymnasium.make(env_id)``, whose
    observation dict :class:`Float32State` (a gymnasium wrapper) turns into float32 entries plus
    ``"state"`` = ``observation`` + ``desired_goal`` (the flat layout of
    :mod:`reskill_rl.envs.layout`), with :class:`~torchrl.envs.StepCounter`,
    :class:`~torchrl.envs.RewardSum` (``"episode_reward"``) and :class:`~torchrl.envs.InitTracker`;
    ``"is_success"`` and ``"sim_unstable"`` (bool ``[1]``, see :data:`reskill_rl.keys.UNSTABLE`)
    are read from gymnasium's info dict. The keys, dtypes and values are those TorchRL's
    ``DoubleToFloat`` and ``CatTensors`` transforms give (``tests/test_envs.py`` checks it); done
    in numpy inside the gymnasium env, the cast and the concatenation cost a few microseconds a
    step, where the two transforms cost about 3% of the env's rate.

    Args:
        env_id: a key of :data:`reskill_rl.envs.registration.TASKS`, e.g. ``"reskill/SlipperyPush-v0"``.
        seed: seeds the env's RNG (object and goal placement, Complex Hook's scenes).
        device: where the env's tensors live. ``None`` (the default) leaves them on the CPU, where
            numpy's arrays become tensors, and the env's ``device`` unset: TorchRL then skips the
            ``TensorDict.to(device)`` of every step, which cost about 15% of the env's rate.
        from_pixels: also render ``"pixels"`` (uint8 ``[480, 480, 3]``); needs ``MUJOCO_GL=egl``
            (set by default) on a headless machine.
        **overrides: ``horizon`` (episode length in steps) and the task's own parameters
            (``reskill envs`` lists them, e.g. ``friction`` for Slippery Push).

    Raises:
        ValueError: an unknown id, or an override's value out of its range (the message names the
            parameter and the allowed range).
        TypeError: an override the task does not accept (the message lists those it does).
    """
    register_envs()
    task = env_class(env_id)
    horizon = overrides.pop("horizon", None)
    horizon = TASKS[env_id][1] if horizon is None else HORIZON.validate("horizon", horizon)
    resolve(task.params, overrides, env_id)  # fail here, with the id in the message, not in a worker
    render = dict(render_mode="rgb_array") if from_pixels else {}
    gym_env = Float32State(gymnasium.make(env_id, max_episode_steps=horizon, **render, **overrides))
    base = GymWrapper(gym_env, device=device, from_pixels=from_pixels, pixels_only=False)
    flag_spec = Composite({key: Categorical(2, shape=(1,), dtype=torch.bool, device=device) for key in _FLAGS})
    base.set_info_dict_reader(_FlagReader(spec=flag_spec))
    env = TransformedEnv(
        base,
        Compose(
            StepCounter(),
            RewardSum(),
            InitTracker(),
        ),
    )
    if seed is not None:
        env.set_seed(seed)
    return env


_FLAGS = (keys.SUCCESS, keys.UNSTABLE)


class _FlagReader(default_info_dict_reader):
    """Reads ``info["is_success"]`` and ``info["sim_unstable"]`` as bool ``[1]``, like ``done``
    (TorchRL's default reader would keep gymnasium's scalar shape and float dtype)."""

    def __init__(self, spec: Composite):
        super().__init__(keys=list(_FLAGS), spec=spec)

    def __call__(self, info_dict: dict, tensordict):
        for key in _FLAGS:
            tensordict.set(key, torch.tensor([bool(info_dict.get(key, False))], device=tensordict.device))
        return tensordict


class Float32State(gymnasium.ObservationWrapper):
    """A goal-dict env's observations as float32, plus ``"state"`` = ``observation`` then
    ``desired_goal`` (float32 ``[S]``), for :func:`make_env`."""

    def __init__(self, env: gymnasium.Env) -> None:
        super().__init__(env)
        spaces = env.observation_space.spaces
        state_dim = spaces[keys.OBSERVATION].shape[0] + spaces[keys.DESIRED_GOAL].shape[0]
        box = lambda shape: gymnasium.spaces.Box(-np.inf, np.inf, shape, np.float32)  # noqa: E731
        self.observation_space = gymnasium.spaces.Dict(
            {**{key: box(space.shape) for key, space in spaces.items()}, keys.STATE: box((state_dim,))})

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = {key: value.astype(np.float32) for key, value in observation.items()}
        out[keys.STATE] = np.concatenate([out[keys.OBSERVATION], out[keys.DESIRED_GOAL]])
        return out
