"""Validated keyword overrides of the task envs (friction, horizon, object set size, ...)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Any


@dataclass(frozen=True)
class Param:
    """One override a task accepts: its default, type and allowed range ``[low, high]``.

    ``low_open=True`` excludes ``low`` itself (for quantities that must be strictly positive).
    """

    default: Any
    low: float
    high: float
    integer: bool = False
    low_open: bool = False
    doc: str = ""

    def range_text(self) -> str:
        left = "(" if self.low_open else "["
        kind = "an integer" if self.integer else "a number"
        return f"{kind} in {left}{self.low}, {self.high}]"

    def validate(self, name: str, value: Any) -> Any:
        """Return ``value`` cast to the parameter's type, or raise ``ValueError`` naming the range."""
        numeric = Integral if self.integer else Real
        if isinstance(value, bool) or not isinstance(value, numeric):
            raise ValueError(f"{name}={value!r} is not valid: expected {self.range_text()}")
        too_low = value <= self.low if self.low_open else value < self.low
        if too_low or value > self.high:
            raise ValueError(f"{name}={value!r} is out of range: expected {self.range_text()}")
        return int(value) if self.integer else float(value)


@dataclass(frozen=True)
class Choice:
    """An override that takes one of a few named values (same interface as :class:`Param`)."""

    default: str
    options: tuple[str, ...]
    doc: str = ""

    def range_text(self) -> str:
        return "one of " + ", ".join(repr(option) for option in self.options)

    def validate(self, name: str, value: Any) -> str:
        """Return ``value``, or raise ``ValueError`` naming the options."""
        if value not in self.options:
            raise ValueError(f"{name}={value!r} is not valid: expected {self.range_text()}")
        return value


def resolve(params: Mapping[str, Param | Choice], overrides: Mapping[str, Any], owner: str) -> dict[str, Any]:
    """Defaults of ``params`` updated by ``overrides``, each validated.

    Raises:
        TypeError: for an override ``owner`` does not accept, in Python's own wording for an
            unexpected keyword (which wrappers such as TorchRL's ``GymEnv`` rely on), followed by
            the list of accepted ones.
        ValueError: for a value out of its range; the message names the parameter and the range.
    """
    unknown = sorted(set(overrides) - set(params))
    if unknown:
        allowed = ", ".join(f"{k} ({p.range_text()})" for k, p in params.items())
        raise TypeError(f"{owner}() got an unexpected keyword argument {unknown[0]!r}; it accepts: {allowed}")
    values = {name: param.default for name, param in params.items()}
    for name, value in overrides.items():
        values[name] = params[name].validate(name, value)
    return values


HORIZON = Param(None, 1, 100_000, integer=True, doc="episode length in env steps (TimeLimit)")
