"""Numpy forward passes of the two networks the skill env runs between simulator steps.

Why by hand: :class:`~reskill_rl.agent.skill_env.SkillEnv` calls the skill decoder and the
residual policy once per inner step, on a batch of 1 to 8 states. At that size torch's per-op
dispatch, not arithmetic, is the cost: the two passes (about 25 ops) took 470 us per inner step
through the ``nn.Module`` s, 320 us as bare ``torch.nn.functional`` calls under
``inference_mode``, and 88 us as these numpy lines (same batch of 8, or of 1; 2 shared cores). The
results are those of the torch modules to float32 rounding (``tests/test_agent.py`` checks both
against them); the random draws stay torch's (``torch.randn``), so a seed gives the same noise.

The decoder is frozen (``SkillEnv`` puts it in eval mode and stops its gradients), so
:class:`NumpyDecoder` copies its weights once, with each eval-mode ``BatchNorm1d`` folded into the
``Linear`` before it. The residual is trained while the env runs, so :class:`NumpyResidual` holds
views of its current parameters and is built anew for every skill (a few microseconds).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch
from torch import nn

from reskill_rl.agent.networks import ResidualPolicy
from reskill_rl.modules.normalization import StateNormalizer
from reskill_rl.modules.skill_vae import ACTION_BOUND, SkillDecoder

Layer = tuple[np.ndarray, np.ndarray, Callable[[np.ndarray], np.ndarray] | None]
"""``(weight [in, out], bias [out], activation)``: ``activation(x @ weight + bias)``."""

_HALF_LOG_2PI = np.float32(0.5 * math.log(2 * math.pi))


def _activation(module: nn.Module) -> Callable[[np.ndarray], np.ndarray]:
    if isinstance(module, nn.ReLU):
        return lambda x: np.maximum(x, 0.0, out=x)
    if isinstance(module, nn.LeakyReLU):
        slope = np.float32(module.negative_slope)
        return lambda x: np.where(x > 0, x, x * slope)
    if isinstance(module, nn.Tanh):
        return lambda x: np.tanh(x, out=x)
    if isinstance(module, nn.ELU):
        alpha = np.float32(module.alpha)
        return lambda x: np.where(x > 0, x, alpha * np.expm1(np.minimum(x, 0.0)))
    raise TypeError(
        f"no numpy pass for a {type(module).__name__} layer (Linear, BatchNorm1d, ReLU, LeakyReLU, Tanh, ELU)"
    )


def mlp_layers(net: nn.Sequential, *, fold_batchnorm: bool = False) -> list[Layer]:
    """``net`` (``Linear`` layers, each followed by an optional ``BatchNorm1d`` and an optional
    activation) as numpy :data:`Layer` s. Weights are views of the parameters (they follow
    in-place updates) unless ``fold_batchnorm``, which copies them with each ``BatchNorm1d``
    folded in at its running statistics (eval mode). Raises ``TypeError`` for any other layer."""
    layers: list[Layer] = []
    modules = list(net)
    i = 0
    while i < len(modules):
        linear = modules[i]
        if not isinstance(linear, nn.Linear):
            raise TypeError(f"expected a Linear layer at position {i} of the network, got {type(linear).__name__}")
        weight, bias = linear.weight.detach(), linear.bias.detach()
        i += 1
        if i < len(modules) and isinstance(modules[i], nn.BatchNorm1d):
            if not fold_batchnorm:
                raise TypeError("a BatchNorm1d layer needs fold_batchnorm=True (a frozen, eval-mode network)")
            norm = modules[i]
            gain = norm.weight.detach().double() / torch.sqrt(norm.running_var.double() + norm.eps)
            weight = weight.double() * gain[:, None]
            bias = (bias.double() - norm.running_mean.double()) * gain + norm.bias.detach().double()
            i += 1
        activation = None
        if i < len(modules) and not isinstance(modules[i], nn.Linear):
            activation = _activation(modules[i])
            i += 1
        if fold_batchnorm:
            layers.append((weight.float().T.contiguous().numpy(), bias.float().contiguous().numpy(), activation))
        else:
            layers.append((weight.numpy().T, bias.numpy(), activation))
    return layers


def run_layers(layers: list[Layer], x: np.ndarray) -> np.ndarray:
    """``x [N, in] -> [N, out]`` through ``layers``."""
    for weight, bias, activation in layers:
        x = x @ weight + bias
        if activation is not None:
            x = activation(x)
    return x


def _normalizer(normalizer: StateNormalizer) -> tuple[np.ndarray, np.ndarray]:
    return normalizer.loc.detach().numpy().copy(), normalizer._gain.detach().numpy().copy()


class NumpyDecoder:
    """A frozen :class:`~reskill_rl.modules.SkillDecoder`'s step form: ``(z [N, Z], states [N, S]) -> [N, A]``
    (float32), from a copy of its weights taken now (eval-mode BatchNorm folded in)."""

    def __init__(self, decoder: SkillDecoder) -> None:
        self.loc, self.gain = _normalizer(decoder.normalizer)
        self.layers = mlp_layers(decoder.net, fold_batchnorm=True)

    def __call__(self, z: np.ndarray, states: np.ndarray) -> np.ndarray:
        x = np.concatenate([z, (states - self.loc) * self.gain], axis=-1)
        return np.tanh(run_layers(self.layers, x)) * np.float32(ACTION_BOUND)


class NumpyResidual:
    """:meth:`ResidualPolicy.act <reskill_rl.agent.networks.ResidualPolicy.act>` on numpy arrays,
    over views of the residual's parameters as they are now (build one per skill)."""

    def __init__(self, residual: ResidualPolicy) -> None:
        head = residual.head
        self.loc, self.gain = _normalizer(head.mean.normalizer)
        self.layers = mlp_layers(head.mean.net)
        log_scale = head.log_std.detach().clamp(*head.log_std_range)
        self.scale = log_scale.exp().numpy()
        self.log_scale = np.log(self.scale)
        beta = residual.noise_correlation
        self.beta = beta.numpy() if isinstance(beta, torch.Tensor) else beta  # a number, or [A]
        self.correlated = residual.correlated

    def act(
        self,
        state: np.ndarray,
        z: np.ndarray,
        decoded: np.ndarray,
        weight: float,
        deterministic: bool,
        noise: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """``(action [N, A], delta [N, A], log_prob [N], noise [N, A] or None)`` as ``ResidualPolicy.act``
        gives them for ``state [N, S]``, ``z [N, Z]``, ``decoded [N, A]``; the fresh noise is a
        ``torch.randn`` draw, so the torch RNG stream is the same as there."""
        x = np.concatenate([(state - self.loc) * self.gain, z, decoded], axis=-1)
        loc = run_layers(self.layers, x)
        if deterministic:
            noise, delta = None, loc
            log_prob = -(self.log_scale + _HALF_LOG_2PI).sum() * np.ones(len(loc), dtype=np.float32)
        else:
            fresh = torch.randn(decoded.shape).numpy()
            beta = self.beta
            noise = fresh if noise is None or not self.correlated else beta * noise + (1.0 - beta * beta) ** 0.5 * fresh
            delta = loc + self.scale * noise
            standard = (delta - loc) / self.scale
            log_prob = -(standard * standard / 2 + self.log_scale + _HALF_LOG_2PI).sum(-1)
        action = np.clip(decoded + np.float32(weight) * delta, -1.0, 1.0)
        return action, delta, log_prob, noise
