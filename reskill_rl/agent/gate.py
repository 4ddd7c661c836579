"""The residual gate of Eq. 4: ``w = 1 / (1 + exp(-k (x - C)))``, ``x`` the global count of env steps."""

from __future__ import annotations

import math

import torch
from torch import nn

PAPER_CENTER = 10_000.0
"""``C`` of the paper (appendix B): the residual is half on at 10k env steps."""

PAPER_RATE = 3e-4
"""``k`` of the paper: ``w`` is 0.047 at the start and 0.95 at 20k steps."""


class ResidualGate(nn.Module):
    """Fades the residual in with the number of env steps the agent has taken.

    The step count is a buffer, so it travels with the residual policy's ``state_dict``: the
    trainer sets it to the global count (:meth:`set_env_steps`) and a collector's weight update
    carries it to every worker, where the skill env reads :meth:`weight` once per skill.

    Args:
        center: ``C``, env steps at which ``w = 0.5``.
        rate: ``k``, per env step.
        enabled: ``False`` keeps ``w = 0`` for ever (the "ReSkill, no residual" ablation).
    """

    def __init__(self, center: float = PAPER_CENTER, rate: float = PAPER_RATE, enabled: bool = True) -> None:
        super().__init__()
        if rate <= 0:
            raise ValueError(f"gate rate k must be positive, got {rate}")
        self.center, self.rate, self.enabled = float(center), float(rate), bool(enabled)
        self.register_buffer("env_steps", torch.zeros((), dtype=torch.float64))

    def set_env_steps(self, env_steps: int) -> None:
        """Set ``x``, the global number of env steps taken so far."""
        self.env_steps.fill_(float(env_steps))

    def weight(self, env_steps: float | None = None) -> float:
        """``w`` at ``env_steps`` (default: the stored count); 0 when the gate is disabled."""
        if not self.enabled:
            return 0.0
        x = float(self.env_steps) if env_steps is None else float(env_steps)
        return 0.5 * (1.0 + math.tanh(0.5 * self.rate * (x - self.center)))  # the logistic, without overflow

    def extra_repr(self) -> str:
        return f"center={self.center:g}, rate={self.rate:g}, enabled={self.enabled}"
