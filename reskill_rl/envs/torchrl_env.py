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
    num_envs: int | None = None,
    device: str | torch.device | None = None,
    from_pixels: bool = False,
    **overrides: Any,
) -> TransformedEnv:
    """Make the TorchRL env of a registered reskill task: one env, or ``num_envs`` of them batched.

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

    With ``num_envs``, the ``GymWrapper`` wraps a ``gymnasium.vector.SyncVectorEnv`` of that many
    such gymnasium envs, stepped in turn in this process: one TorchRL env of batch size
    ``[num_envs]`` with the same keys, dtypes and per-env values (each key gains the leading
    ``[num_envs]``), which pays TorchRL's per-step machinery once per batch instead of once per
    env as a ``SerialEnv`` of single envs does. The vector env's auto-reset is off
    (``AutoresetMode.DISABLED``): TorchRL resets the finished sub-envs itself, through the vector
    env's ``reset_mask``, so the step that ends an episode returns its true last observation.

    Args:
        env_id: a key of :data:`reskill_rl.envs.registration.TASKS`, e.g. ``"reskill/SlipperyPush-v0"``.
        seed: seeds the env's RNG (object and goal placement, Complex Hook's scenes); with
            ``num_envs``, sub-env ``i`` is seeded ``seed + i`` (gymnasium's vector envs).
        num_envs: ``None`` (the default): one env, batch size ``[]``; an integer >= 1: that many
            sub-envs in one env of batch size ``[num_envs]`` (not with ``from_pixels``).
        device: where the env's tensors live. ``None`` (the default) leaves them on the CPU, where
            numpy's arrays become tensors, and the env's ``device`` unset: TorchRL then skips the
            ``TensorDict.to(device)`` of every step, which cost about 15% of the env's rate.
        from_pixels: also render ``"pixels"`` (uint8 ``[480, 480, 3]``); needs ``MUJOCO_GL=egl``
            (set by default) on a headless machine.
        **overrides: ``horizon`` (episode length in steps) and the task's own parameters
            (``reskill envs`` lists them, e.g. ``friction`` for Slippery Push).

    Raises:
        ValueError: an unknown id, an override's value out of its range (the message names the
            parameter and the allowed range), or a bad ``num_envs``.
        TypeError: an override the task does not accept (the message lists those it does).
    """
    register_envs()
    task = env_class(env_id)
    horizon = overrides.pop("horizon", None)
    horizon = TASKS[env_id].horizon if horizon is None else HORIZON.validate("horizon", horizon)
    resolve(task.params, overrides, env_id)  # fail here, with the id in the message, not in a worker
    if num_envs is not None and (not isinstance(num_envs, int) or num_envs < 1 or from_pixels):
        raise ValueError(f"num_envs must be None or an integer >= 1 (and not with from_pixels), got {num_envs!r}")
    render = dict(render_mode="rgb_array") if from_pixels else {}

    def single() -> Float32State:
        return Float32State(gymnasium.make(env_id, max_episode_steps=horizon, **render, **overrides))

    if num_envs is None:
        base = GymWrapper(single(), device=device, from_pixels=from_pixels, pixels_only=False)
    else:
        vector = gymnasium.vector.SyncVectorEnv(
            [single] * num_envs, autoreset_mode=gymnasium.vector.AutoresetMode.DISABLED
        )
        base = GymWrapper(vector, device=device)
    batch = () if num_envs is None else (num_envs,)
    flag_spec = Composite(
        {key: Categorical(2, shape=(*batch, 1), dtype=torch.bool, device=device) for key in _FLAGS}, shape=batch
    )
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
    """Reads ``info["is_success"]`` and ``info["sim_unstable"]`` as bool ``[*B, 1]``, like ``done``
    (TorchRL's default reader would keep gymnasium's scalar shape and float dtype). A vector env's
    info holds each key as an array over its sub-envs, absent (``False``) where none set it."""

    def __init__(self, spec: Composite):
        super().__init__(keys=list(_FLAGS), spec=spec)
        self._shape = (*spec.shape, 1)

    def __call__(self, info_dict: dict, tensordict):
        for key in _FLAGS:
            flag = np.asarray(info_dict.get(key, False), dtype=bool)
            tensordict.set(
                key,
                torch.from_numpy(np.broadcast_to(flag, self._shape[:-1]).reshape(self._shape).copy()).to(
                    tensordict.device
                ),
            )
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
            {**{key: box(space.shape) for key, space in spaces.items()}, keys.STATE: box((state_dim,))}
        )

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = {key: value.astype(np.float32) for key, value in observation.items()}
        out[keys.STATE] = np.concatenate([out[keys.OBSERVATION], out[keys.DESIRED_GOAL]])
        return out
