"""Correlated Perlin noise on a controller's position actions (appendix E).

One-dimensional gradient ("Perlin") noise per action axis: random gradients on an integer
lattice, blended with Perlin's quintic fade, so the noise is smooth in time and fresh for every
trajectory. Written here rather than taken from the ``perlin-noise`` package because it is a few
vectorised lines that draw from a NumPy ``Generator`` (seedable, fork-safe, no per-call
objects), while that package seeds itself and evaluates one point per call.

Defaults reproduce the reference's action noise: per step ``t`` the noise is sampled at
``t * time_scale * frequency`` (the reference's ``PerlinNoise(octaves=3)`` at ``t / 1000`` is a
single octave of frequency 3), with gradients of +-1 as that package has in one dimension, and
added to dx, dy, dz, never to the gripper. The reference scales the package's value by 0.5, and
that package's value is half of standard Perlin noise (its mean |value| at step 49 is 0.073; the
standard formula here gives 0.143), so ``amplitude`` = 0.25 gives the same noise: about +-0.04
action units (2 mm per step) within 50 steps. Because the lattice point 0 is
a zero of Perlin noise, the reference's noise is a slow drift that starts at exactly 0;
``random_offset=True`` starts each trajectory at a random point of the noise instead, for more
diversity.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class PerlinNoiseConfig:
    """Parameters of :class:`PerlinNoise` (dimensionless; one action unit is 5 cm)."""

    amplitude: float = 0.25
    frequency: float = 3.0
    time_scale: float = 1e-3
    octaves: int = 1
    persistence: float = 0.5
    random_offset: bool = False

    def __post_init__(self):
        checks = {
            "amplitude": self.amplitude >= 0,
            "frequency": self.frequency > 0,
            "time_scale": self.time_scale > 0,
            "octaves": isinstance(self.octaves, int) and self.octaves >= 1,
            "persistence": 0 < self.persistence <= 1,
        }
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            raise ValueError(
                f"bad Perlin noise parameters {bad} in {self}: amplitude >= 0, frequency > 0, "
                "time_scale > 0, octaves an integer >= 1, persistence in (0, 1]"
            )

    def to_dict(self) -> dict:
        return asdict(self)


def _fade(t: np.ndarray) -> np.ndarray:
    return t * t * t * (t * (t * 6 - 15) + 10)


class PerlinNoise:
    """A noise sequence for one trajectory: ``noise[t]`` is ``[3]`` for dx, dy, dz.

    Args:
        length: number of steps ``T``.
        rng: the trajectory's generator (a fresh, seeded one per trajectory).
        config: the noise parameters.

    Attributes:
        values: float64 ``[T, 3]``; the action noise at step ``t`` is ``[*values[t], 0]``.
    """

    def __init__(self, length: int, rng: np.random.Generator, config: PerlinNoiseConfig = PerlinNoiseConfig()):
        steps = np.arange(length, dtype=np.float64)[:, None]  # [T, 1]
        total = np.zeros((length, 3))
        for octave in range(config.octaves):
            x = steps * config.time_scale * config.frequency * 2**octave
            if config.random_offset:
                x = x + rng.uniform(0, 256, size=3)
            cells = int(np.floor(x.max())) + 2
            gradients = rng.choice([-1.0, 1.0], size=(cells, 3))
            left = np.floor(x).astype(np.int64) - np.floor(x.min(axis=0)).astype(np.int64)
            frac = x - np.floor(x)
            g0 = np.take_along_axis(gradients, left, axis=0)
            g1 = np.take_along_axis(gradients, left + 1, axis=0)
            total += config.persistence**octave * (g0 * frac + _fade(frac) * (g1 * (frac - 1) - g0 * frac))
        self.values = config.amplitude * total
