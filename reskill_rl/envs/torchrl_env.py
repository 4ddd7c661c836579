"""``make_env``: a reskill task as a TorchRL env (TorchRL's ``GymEnv`` plus standard transforms)."""

from __future__ import annotations

from typing import Any

import torch
from torchrl.data import Categorical, Composite
from torchrl.envs import (
    CatTensors,
    Compose,
    DoubleToFloat,
    GymEnv,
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
    device: str | torch.device = "cpu",
    from_pixels: bool = False,
    **overrides: Any,
) -> TransformedEnv:
    """Make the TorchRL env of a registered reskill task.

    The env is TorchRL's :class:`~torchrl.envs.GymEnv` over ``gymnasium.make(env_id)`` with:
    :class:`~torchrl.envs.DoubleToFloat` (every observation float32),
    :class:`~torchrl.envs.CatTensors` (``"state"`` = ``observation`` + ``desired_goal``, the
    flat layout of :mod:`reskill_rl.envs.layout`), :class:`~torchrl.envs.StepCounter`,
    :class:`~torchrl.envs.RewardSum` (``"episode_reward"``) and
    :class:`~torchrl.envs.InitTracker`; ``"is_success"`` and ``"sim_unstable"`` (bool ``[1]``,
    see :data:`reskill_rl.keys.UNSTABLE`) are read from gymnasium's info dict.

    Args:
        env_id: a key of :data:`reskill_rl.envs.registration.TASKS`, e.g. ``"reskill/SlipperyPush-v0"``.
        seed: seeds the env's RNG (object and goal placement, Complex Hook's scenes).
        device: where the env's tensors live.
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
    kwargs: dict[str, Any] = dict(overrides, max_episode_steps=horizon)
    if from_pixels:
        kwargs.update(from_pixels=True, pixels_only=False, render_mode="rgb_array")
    base = GymEnv(env_id, device=device, **kwargs)
    flag_spec = Composite({key: Categorical(2, shape=(1,), dtype=torch.bool, device=device) for key in _FLAGS})
    base.set_info_dict_reader(_FlagReader(spec=flag_spec))
    env = TransformedEnv(
        base,
        Compose(
            DoubleToFloat(),
            CatTensors(in_keys=[keys.OBSERVATION, keys.DESIRED_GOAL], out_key=keys.STATE, del_keys=False, sort=False),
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
