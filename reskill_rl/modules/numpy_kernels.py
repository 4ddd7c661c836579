"""Numpy forms of small networks, for loops that call a network once per env step.

Why by hand: :class:`~reskill_rl.agent.skill_env.SkillEnv` calls the skill decoder and the
residual policy once per inner step, on a batch of 1 to 8 states. At that size torch's per-op
dispatch, not arithmetic, is the cost: the two passes (about 25 ops) took 470 us per inner step
through the ``nn.Module`` s, 320 us as bare ``torch.nn.functional`` calls under
``inference_mode``, and 88 us in numpy (same batch of 8, or of 1; 2 shared cores).

Each module with such a form exports it as ``numpy_kernel()``, next to its torch definition:
:meth:`StateNormalizer.numpy_kernel <reskill_rl.modules.normalization.StateNormalizer.numpy_kernel>`,
:meth:`SkillDecoder.numpy_kernel <reskill_rl.modules.skill_vae.SkillDecoder.numpy_kernel>` and the
agent's ``StateMLP``, ``GaussianHead`` and ``ResidualPolicy`` (:mod:`reskill_rl.agent.networks`).
Each equals its module to float32 rounding (``tests/test_step_kernels.py``). This file holds what
they share: an MLP as a list of numpy :data:`Layer` s.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import nn

Layer = tuple[np.ndarray, np.ndarray, Callable[[np.ndarray], np.ndarray] | None]
"""``(weight [in, out], bias [out], activation)``: ``activation(x @ weight + bias)``."""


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
