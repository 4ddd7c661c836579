"""Interleaved timing: a subject and its baseline measured in alternating chunks of one sitting.

On a shared machine another process can take a core for seconds at a time. Alternating short
chunks (A, B, A, B, ...) lets such noise hit both sides, and the median of the per-round ratios
cancels slow drift that a ratio of two separate long runs would not.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any


def rounds(budget_s: float, min_rounds: int = 3) -> Iterator[int]:
    """Round indices ``0, 1, ...`` until ``budget_s`` seconds of wall time have passed, and at least
    ``min_rounds`` rounds (a round is one chunk of every side)."""
    start = time.perf_counter()
    index = 0
    while index < min_rounds or time.perf_counter() - start < budget_s:
        yield index
        index += 1


def timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    """``(fn(), seconds it took)``."""
    start = time.perf_counter()
    result = fn()
    return result, time.perf_counter() - start


@dataclass
class Rates:
    """Per-round rates (units per second) of one side; ``rounds`` of them, in order."""

    values: list[float] = field(default_factory=list)

    def add(self, units: float, seconds: float) -> float:
        """Record one chunk of ``units`` done in ``seconds``; returns its rate."""
        rate = units / seconds
        self.values.append(rate)
        return rate

    @property
    def median(self) -> float:
        return statistics.median(self.values)


def paired_ratio(subject: Rates, baseline: Rates) -> float:
    """Median over rounds of ``subject / baseline``, each pair measured back to back."""
    if len(subject.values) != len(baseline.values) or not subject.values:
        raise ValueError(
            f"need equal, non-zero numbers of rounds, got {len(subject.values)} and {len(baseline.values)}"
        )
    return statistics.median(s / b for s, b in zip(subject.values, baseline.values, strict=True))


def result_row(subject: Rates, baseline: Rates, what: str, unit: str = "env steps/s", **extra: Any) -> dict[str, Any]:
    """The JSON row of a stage: ``steps_per_s`` and ``baseline_steps_per_s`` (medians over rounds),
    ``ratio`` (:func:`paired_ratio`), ``rounds``, ``baseline`` (``what`` it is, in a few words),
    ``unit`` and ``extra`` fields."""
    return {
        "steps_per_s": subject.median,
        "baseline_steps_per_s": baseline.median,
        "ratio": paired_ratio(subject, baseline),
        "rounds": len(subject.values),
        "baseline": what,
        "unit": unit,
        **extra,
    }
