"""State normalisation that lives inside the skill model, so no caller normalises by hand.

The statistics are buffers (saved in the model's ``state_dict`` and moved by ``.to()``); the
encoder, decoder and prior each hold a reference to the same :class:`StateNormalizer` and apply
it to the raw states they are given. Actions are never normalised: they already lie in
``[-1, 1]``.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

DEFAULT_MIN_SCALE = 1e-3
"""Fitted per-dimension std (in the state's own units: m, m/step, rad) below which a dimension
counts as constant in the data.

A constant dimension, e.g. the goal height of demonstrations whose goals all lie on the table,
carries nothing a model could learn from: the weights that read it never received a gradient.
Dividing by its ~0 std would turn any downstream change into a huge input (Table Cleanup's goal
rests on the tray's base, 1.6 cm above the table: 16 floored stds, enough to stop every skill).
So :meth:`StateNormalizer.fit` marks such dimensions ``constant`` and the normaliser maps them
to 0, the value they always had in training."""


class StateNormalizer(nn.Module):
    """``(s - loc) / scale`` over the last dimension; identity until fitted.

    Args:
        state_dim: ``S``, the size of a flat state.
        loc: optional mean ``[S]``; default zeros.
        scale: optional std ``[S]`` (must be positive); default ones.

    Buffers: ``loc`` float32 ``[S]``, ``scale`` float32 ``[S]``, ``constant`` bool ``[S]`` (dimensions
    that did not vary in the fitted data; normalised to 0 whatever their value), ``fitted`` bool
    ``[]`` (set by :meth:`fit` and :meth:`from_stats`; a skill model trained with
    ``fitted == False`` saw raw states).

    Example:
        >>> norm = StateNormalizer(3).fit(torch.tensor([[0.0, 1.0, 5.0], [2.0, 3.0, 5.0]]))
        >>> norm(torch.tensor([1.0, 2.0, 5.0]))
        tensor([0., 0., 0.])
    """

    def __init__(self, state_dim: int, loc: Tensor | None = None, scale: Tensor | None = None) -> None:
        super().__init__()
        self.state_dim = int(state_dim)
        self.register_buffer("loc", torch.zeros(self.state_dim))
        self.register_buffer("scale", torch.ones(self.state_dim))
        self.register_buffer("constant", torch.zeros(self.state_dim, dtype=torch.bool))
        self.register_buffer("fitted", torch.tensor(False))
        self.register_buffer("_gain", torch.ones(self.state_dim), persistent=False)  # 1 / scale, 0 where constant
        if loc is not None or scale is not None:
            self.set_stats(
                torch.zeros(self.state_dim) if loc is None else loc,
                torch.ones(self.state_dim) if scale is None else scale,
            )

    @classmethod
    def from_stats(cls, loc: Tensor, scale: Tensor) -> StateNormalizer:
        """A normaliser with the given mean and std (both ``[S]``)."""
        loc = torch.as_tensor(loc)
        return cls(loc.shape[-1], loc=loc, scale=scale)

    @torch.no_grad()
    def set_stats(self, loc: Tensor, scale: Tensor, constant: Tensor | None = None) -> StateNormalizer:
        """Set mean and std (``[S]`` each; ``scale > 0``) and the constant dimensions (bool ``[S]``,
        default none) in place; returns ``self``."""
        loc = torch.as_tensor(loc, dtype=self.loc.dtype, device=self.loc.device)
        scale = torch.as_tensor(scale, dtype=self.scale.dtype, device=self.scale.device)
        if loc.shape != (self.state_dim,) or scale.shape != (self.state_dim,):
            raise ValueError(
                f"normaliser statistics must have shape [{self.state_dim}], got loc {tuple(loc.shape)} "
                f"and scale {tuple(scale.shape)}"
            )
        if not torch.isfinite(loc).all() or not (torch.isfinite(scale) & (scale > 0)).all():
            raise ValueError("normaliser statistics must be finite, with scale > 0")
        self.loc.copy_(loc)
        self.scale.copy_(scale)
        self.constant.copy_(torch.zeros_like(self.constant) if constant is None else torch.as_tensor(constant))
        self.fitted.fill_(True)
        self._refresh_gain()
        return self

    def _refresh_gain(self) -> None:
        with torch.no_grad():
            self._gain.copy_(torch.where(self.constant, torch.zeros_like(self.scale), self.scale.reciprocal()))

    def _load_from_state_dict(
        self, state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs
    ):
        # Checkpoints from before the ``constant`` buffer: fit() had floored exactly those
        # dimensions' std at DEFAULT_MIN_SCALE (as BatchNorm fills in num_batches_tracked).
        scale_key, constant_key = prefix + "scale", prefix + "constant"
        if constant_key not in state_dict and scale_key in state_dict:
            state_dict[constant_key] = state_dict[scale_key] <= DEFAULT_MIN_SCALE * (1 + 1e-4)
        super()._load_from_state_dict(
            state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs
        )
        self._refresh_gain()

    @torch.no_grad()
    def fit(
        self, states: Tensor, min_scale: float = DEFAULT_MIN_SCALE, ignore: Tensor | None = None
    ) -> StateNormalizer:
        """Set ``loc``/``scale`` to the mean and std of ``states`` ``[..., S]``; returns ``self``.

        Statistics are accumulated in float64. A dimension whose std is below ``min_scale``
        (:data:`DEFAULT_MIN_SCALE`) is marked constant, and its scale set to ``min_scale``.
        ``ignore`` (bool ``[S]``) marks more dimensions constant: ones that vary in the data only
        by jitter the model should not read (the hook data's never-turning block, whose
        orientation has a std of a few mrad, see ``recipes/configs/skills/hook.yaml``).
        """
        if states.shape[-1] != self.state_dim:
            raise ValueError(f"fit got states of size {states.shape[-1]}, the normaliser expects {self.state_dim}")
        flat = states.reshape(-1, self.state_dim).to(torch.float64)
        if flat.shape[0] < 2:
            raise ValueError("fit needs at least two states")
        loc, std = flat.mean(0), flat.std(0)
        constant = std < min_scale
        if ignore is not None:
            ignore = torch.as_tensor(ignore, dtype=torch.bool)
            if ignore.shape != (self.state_dim,):
                raise ValueError(f"ignore must be a bool mask of shape [{self.state_dim}], got {tuple(ignore.shape)}")
            constant = constant | ignore
        return self.set_stats(loc, std.clamp_min(min_scale), constant=constant)

    def forward(self, states: Tensor) -> Tensor:
        """Normalised states, same shape as ``states`` ``[..., S]``; 0 in the constant dimensions."""
        return (states - self.loc) * self._gain

    def numpy_kernel(self) -> NumpyNormalizer:
        """:meth:`forward` on float32 numpy arrays, from a copy of the statistics as they are now
        (:mod:`reskill_rl.modules.numpy_kernels` says why numpy)."""
        return NumpyNormalizer(self.loc.detach().numpy().copy(), self._gain.detach().numpy().copy())

    def extra_repr(self) -> str:
        constant = self.constant.nonzero().flatten().tolist()
        return f"state_dim={self.state_dim}, fitted={bool(self.fitted)}, constant={constant}"


class NumpyNormalizer:
    """``states [..., S] -> (states - loc) * gain``: :class:`StateNormalizer` on numpy arrays.

    ``loc`` and ``gain`` (float32 ``[S]``; ``gain`` is ``1 / scale``, 0 in the constant dimensions)
    are copies taken by :meth:`StateNormalizer.numpy_kernel`.
    """

    __slots__ = ("loc", "gain")

    def __init__(self, loc: np.ndarray, gain: np.ndarray) -> None:
        self.loc, self.gain = loc, gain

    def __call__(self, states: np.ndarray) -> np.ndarray:
        return (states - self.loc) * self.gain
