"""State normalisation that lives inside the skill model, so no caller normalises by hand.

The statistics are buffers (saved in the model's ``state_dict`` and moved by ``.to()``); the
encoder, decoder and prior each hold a reference to the same :class:`StateNormalizer` and apply
it to the raw states they are given. Actions are never normalised: they already lie in
``[-1, 1]``.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

DEFAULT_MIN_SCALE = 1e-3
"""Floor on a fitted per-dimension std, in the state's own units (m, m/step, rad).

A dimension that is (nearly) constant in the data, e.g. the goal height of pushing-only data,
would otherwise be divided by ~0 and turn any downstream deviation into a huge input."""


class StateNormalizer(nn.Module):
    """``(s - loc) / scale`` over the last dimension; identity until fitted.

    Args:
        state_dim: ``S``, the size of a flat state.
        loc: optional mean ``[S]``; default zeros.
        scale: optional std ``[S]`` (must be positive); default ones.

    Buffers: ``loc`` float32 ``[S]``, ``scale`` float32 ``[S]``, ``fitted`` bool ``[]`` (set by
    :meth:`fit` and :meth:`from_stats`; a skill model trained with ``fitted == False`` saw raw
    states).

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
        self.register_buffer("fitted", torch.tensor(False))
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
    def set_stats(self, loc: Tensor, scale: Tensor) -> StateNormalizer:
        """Set mean and std (``[S]`` each; ``scale > 0``) in place; returns ``self``."""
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
        self.fitted.fill_(True)
        return self

    @torch.no_grad()
    def fit(self, states: Tensor, min_scale: float = DEFAULT_MIN_SCALE) -> StateNormalizer:
        """Set ``loc``/``scale`` to the mean and std of ``states`` ``[..., S]``; returns ``self``.

        Statistics are accumulated in float64. Each std is floored at ``min_scale``
        (:data:`DEFAULT_MIN_SCALE`).
        """
        if states.shape[-1] != self.state_dim:
            raise ValueError(f"fit got states of size {states.shape[-1]}, the normaliser expects {self.state_dim}")
        flat = states.reshape(-1, self.state_dim).to(torch.float64)
        if flat.shape[0] < 2:
            raise ValueError("fit needs at least two states")
        loc = flat.mean(0)
        scale = flat.std(0).clamp_min(min_scale)
        return self.set_stats(loc, scale)

    def forward(self, states: Tensor) -> Tensor:
        """Normalised states, same shape as ``states`` ``[..., S]``."""
        return (states - self.loc) / self.scale

    def extra_repr(self) -> str:
        return f"state_dim={self.state_dim}, fitted={bool(self.fitted)}"
