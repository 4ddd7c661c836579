"""The skill VAE (appendix A.0.1): an LSTM encoder q(z | s, a) and a closed-loop decoder p(a_t | z, s_t).

Both read *raw* states and normalise them with the :class:`~reskill_rl.modules.normalization.StateNormalizer`
they are given. Shapes: ``B`` windows, ``H`` steps per window (10), ``S`` state size (22 block, 43
hook), ``A`` action size (4), ``Z`` latent size (4).

The TensorDict keys of a skill window (batch ``[B]``) and of what the modules write are the
constants :data:`STATES` ... :data:`DECODED_ACTIONS` below (shapes per window).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from tensordict.nn import (
    InteractionType,
    ProbabilisticTensorDictModule,
    ProbabilisticTensorDictSequential,
    TensorDictModule,
)
from torch import Tensor, nn

from reskill_rl import keys
from reskill_rl.modules.normalization import NumpyNormalizer, StateNormalizer
from reskill_rl.modules.numpy_kernels import Layer, mlp_layers, run_layers

# TensorDict keys, named once in reskill_rl.keys (shapes there).
STATES, ACTIONS = keys.WINDOW_STATES, keys.WINDOW_ACTIONS
Z_LOC, Z_SCALE, Z, DECODED_ACTIONS = keys.Z_LOC, keys.Z_SCALE, keys.SKILL_Z, keys.DECODED_ACTIONS

ACTION_BOUND = 1.0 - 1e-6
"""Decoder output is ``ACTION_BOUND * tanh(x)``: float32 ``tanh`` rounds to exactly 1.0 for
``|x| > ~9``; the factor keeps every output strictly inside ``(-1, 1)`` (max 0.999999) and costs
nothing in reach (actions are clipped to [-1, 1] by the env anyway)."""
_ACTION_BOUND_F32 = np.float32(ACTION_BOUND)

LOGVAR_RANGE = (-20.0, 8.0)
"""Clamp on the encoder's log-variance head (``scale_mapping="exp"``): std in [4.5e-5, 54.6]."""

MIN_SOFTPLUS_SCALE = 1e-4
"""Floor added to ``softplus`` (``scale_mapping="softplus"``)."""

_ACTIVATIONS = {"relu": nn.ReLU, "leaky_relu": nn.LeakyReLU}


def activation_class(name: str) -> type[nn.Module]:
    """``"relu"`` (the paper) or ``"leaky_relu"`` (the reference code, slope 0.01)."""
    try:
        return _ACTIVATIONS[name]
    except KeyError:
        raise ValueError(f"unknown activation {name!r}; choose one of {sorted(_ACTIVATIONS)}") from None


def bn_mlp(in_dim: int, hidden: Sequence[int], out_dim: int, activation: str = "relu") -> nn.Sequential:
    """``Linear -> BatchNorm1d -> act`` for each hidden size, then a final ``Linear`` to ``out_dim``.

    With ``hidden=(64, 32)`` this is the appendix's "3 linear layers with batch normalisation and
    ReLU". Input ``[N, in_dim]`` (2-D: BatchNorm1d reads a 3-D input as ``[N, C, L]``).
    """
    act = activation_class(activation)
    layers: list[nn.Module] = []
    width = in_dim
    for size in hidden:
        layers += [nn.Linear(width, size), nn.BatchNorm1d(size), act()]
        width = size
    layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


class SkillEncoder(nn.Module):
    """``q(z | s, a)``: LSTM over ``concat(norm(s_t), a_t)``, last hidden state -> BN-MLP -> ``(mu, sigma)``.

    Args:
        state_dim: ``S``.
        action_dim: ``A`` (4).
        z_dim: ``Z`` (4).
        lstm_hidden: LSTM units (128, one layer, zero initial state).
        mlp_hidden: hidden sizes of the BN-MLP head ((64, 32)).
        activation: ``"relu"`` (paper) or ``"leaky_relu"`` (reference).
        scale_mapping: how the second head becomes ``sigma``: ``"exp"`` reads it as a log-variance,
            ``sigma = exp(0.5 * clamp(logvar, *LOGVAR_RANGE))`` (the reference; the default), or
            ``"softplus"``: ``sigma = softplus(x) + MIN_SOFTPLUS_SCALE``.
        normalizer: the shared state normaliser; a fresh identity one if ``None``.

    ``forward(states [..., H, S], actions [..., H, A]) -> (loc [..., Z], scale [..., Z])``.
    """

    def __init__(
        self,
        state_dim: int,
        action_dim: int = 4,
        z_dim: int = 4,
        lstm_hidden: int = 128,
        mlp_hidden: Sequence[int] = (64, 32),
        activation: str = "relu",
        scale_mapping: str = "exp",
        normalizer: StateNormalizer | None = None,
    ) -> None:
        super().__init__()
        if scale_mapping not in ("exp", "softplus"):
            raise ValueError(f"scale_mapping must be 'exp' or 'softplus', got {scale_mapping!r}")
        self.state_dim, self.action_dim, self.z_dim = state_dim, action_dim, z_dim
        self.scale_mapping = scale_mapping
        self.normalizer = normalizer if normalizer is not None else StateNormalizer(state_dim)
        self.lstm = nn.LSTM(state_dim + action_dim, lstm_hidden, num_layers=1, batch_first=True)
        self.head = bn_mlp(lstm_hidden, mlp_hidden, 2 * z_dim, activation)

    def forward(self, states: Tensor, actions: Tensor) -> tuple[Tensor, Tensor]:
        lead, horizon = states.shape[:-2], states.shape[-2]
        x = torch.cat([self.normalizer(states), actions], dim=-1).reshape(-1, horizon, self.state_dim + self.action_dim)
        _, (h_n, _) = self.lstm(x)
        loc, raw = self.head(h_n[-1]).chunk(2, dim=-1)
        if self.scale_mapping == "exp":
            scale = torch.exp(0.5 * raw.clamp(*LOGVAR_RANGE))
        else:
            scale = nn.functional.softplus(raw) + MIN_SOFTPLUS_SCALE
        return loc.reshape(*lead, self.z_dim), scale.reshape(*lead, self.z_dim)


class SkillDecoder(nn.Module):
    """``p(a_t | z, s_t)``: BN-MLP over ``concat(z, norm(s_t))`` -> ``ACTION_BOUND * tanh``; closed loop.

    One action per observed state, with the same ``z`` for every step of a skill. Two call forms:

    - a window: ``forward(z [..., Z], states [..., H, S]) -> [..., H, A]`` (training);
    - a step: ``forward(z [..., Z], states [..., S]) -> [..., A]`` (the skill env, every step).

    The step form is the fast path (one flat MLP pass, no expansion). **Put the decoder in eval
    mode for RL**: BatchNorm then uses its running statistics, so batch size 1 works and an action
    does not depend on the other envs in the batch (train-mode BatchNorm refuses batch 1).

    Args: as :class:`SkillEncoder` (``mlp_hidden`` (64, 32), ``activation``, ``normalizer``).
    """

    def __init__(
        self,
        state_dim: int,
        action_dim: int = 4,
        z_dim: int = 4,
        mlp_hidden: Sequence[int] = (64, 32),
        activation: str = "relu",
        normalizer: StateNormalizer | None = None,
    ) -> None:
        super().__init__()
        self.state_dim, self.action_dim, self.z_dim = state_dim, action_dim, z_dim
        self.normalizer = normalizer if normalizer is not None else StateNormalizer(state_dim)
        self.net = bn_mlp(z_dim + state_dim, mlp_hidden, action_dim, activation)

    def forward(self, z: Tensor, states: Tensor) -> Tensor:
        if states.dim() == z.dim() + 1:  # a window: tile z over the H steps
            z = z.unsqueeze(-2).expand(*states.shape[:-1], self.z_dim)
        elif states.shape[:-1] != z.shape[:-1]:
            raise ValueError(
                f"decoder got z {tuple(z.shape)} and states {tuple(states.shape)}: expected z [..., {self.z_dim}] "
                f"with states [..., {self.state_dim}] (a step) or [..., H, {self.state_dim}] (a window)"
            )
        lead = states.shape[:-1]
        x = torch.cat([z, self.normalizer(states)], dim=-1).reshape(-1, self.z_dim + self.state_dim)
        return (ACTION_BOUND * torch.tanh(self.net(x))).reshape(*lead, self.action_dim)

    def numpy_kernel(self) -> NumpyDecoder:
        """The step form on float32 numpy arrays, ``(z [N, Z], states [N, S]) -> [N, A]``, from a copy
        of the weights taken now, each ``BatchNorm1d`` folded in at its running statistics (the
        eval-mode decoder; :mod:`reskill_rl.modules.numpy_kernels` says why numpy)."""
        return NumpyDecoder(self.normalizer.numpy_kernel(), mlp_layers(self.net, fold_batchnorm=True))


class NumpyDecoder:
    """:meth:`SkillDecoder.numpy_kernel`: ``ACTION_BOUND * tanh(MLP(concat(z, norm(states))))`` on numpy.

    ``__call__(z [N, Z], states [N, S]) -> [N, A]`` (float32).
    """

    __slots__ = ("normalize", "layers")

    def __init__(self, normalize: NumpyNormalizer, layers: list[Layer]) -> None:
        self.normalize, self.layers = normalize, layers

    def __call__(self, z: np.ndarray, states: np.ndarray) -> np.ndarray:
        x = np.concatenate([z, self.normalize(states)], axis=-1)
        return np.tanh(run_layers(self.layers, x)) * _ACTION_BOUND_F32


def encoder_module(
    encoder: SkillEncoder,
    *,
    states_key=STATES,
    actions_key=ACTIONS,
    loc_key=Z_LOC,
    scale_key=Z_SCALE,
    z_key=Z,
) -> ProbabilisticTensorDictSequential:
    """The encoder as a TensorDict module: reads states/actions, writes ``z_loc``, ``z_scale`` and ``z``.

    ``z`` is a reparameterised sample of ``Normal(z_loc, z_scale)`` (``rsample``) by default
    (``InteractionType.RANDOM``); under ``set_interaction_type(InteractionType.DETERMINISTIC)``
    (or TorchRL's ``set_exploration_type``) it is ``z_loc``.
    """
    return ProbabilisticTensorDictSequential(
        TensorDictModule(encoder, in_keys=[states_key, actions_key], out_keys=[loc_key, scale_key]),
        ProbabilisticTensorDictModule(
            in_keys={"loc": loc_key, "scale": scale_key},
            out_keys=[z_key],
            distribution_class=torch.distributions.Normal,
            distribution_kwargs={"validate_args": False},
            default_interaction_type=InteractionType.RANDOM,
        ),
    )


def decoder_module(decoder: SkillDecoder, *, z_key=Z, states_key=STATES, out_key=DECODED_ACTIONS) -> TensorDictModule:
    """The decoder as a TensorDictModule: ``(z, states) -> decoded actions`` (window or step form)."""
    return TensorDictModule(decoder, in_keys=[z_key, states_key], out_keys=[out_key])
