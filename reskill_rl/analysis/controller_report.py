"""How good the scripted controllers are on their collection env and on each downstream task.

The evidence behind appendix E.1: the controllers should succeed on the empty collection table
and fall short downstream. An episode here runs to its time limit and succeeds when the task's
success test holds at its last step (the object is at its goal and stays there), the measure
the RL evaluation uses too.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context

import numpy as np

from reskill_rl.controllers.block import PickPlaceController
from reskill_rl.controllers.noise import PerlinNoiseConfig

_BLOCK_ENVS = (
    "reskill/FetchBlockSkills-v0",
    "reskill/SlipperyPush-v0",
    "reskill/TableCleanup-v0",
    "reskill/PyramidStack-v0",
)
REPORT_PAIRS: dict[str, tuple[str, ...]] = {
    "push": _BLOCK_ENVS,
    "pick_place": _BLOCK_ENVS,
    "pick_place_reference": _BLOCK_ENVS,
    "hook": ("reskill/FetchHookSkills-v0", "reskill/ComplexHook-v0"),
}
"""Controller label -> its collection env first, then the downstream tasks it is meant for."""

VARIANTS: dict[str, tuple[str, dict]] = {"pick_place_reference": ("pick_place", PickPlaceController.REFERENCE_SETTINGS)}
"""Labels that are a controller with settings: label -> (controller name, its settings)."""


@dataclass(frozen=True)
class ReportRow:
    """One row of ``reskill controllers``: a controller's success rate on one env, clean and with
    noise, over ``episodes`` episodes."""

    controller: str
    env_id: str
    success_clean: float
    success_noisy: float
    episodes: int


def success_rate(controller: str, env_id: str, episodes: int, seed: int, noise: PerlinNoiseConfig | None) -> float:
    """Share of ``episodes`` seeded episodes whose last step is a success; ``controller`` is a
    label of :data:`REPORT_PAIRS`."""
    import gymnasium as gym

    import reskill_rl  # noqa: F401  (registers the ids in a fresh worker)
    from reskill_rl.controllers import make_controller
    from reskill_rl.data.episodes import episode_rng, seeded_episode

    env = gym.make(env_id)
    name, settings = VARIANTS.get(controller, (controller, {}))
    policy = make_controller(name, **settings)
    wins = [
        seeded_episode(env, policy, episode_rng(seed, e), noise, stop_on_success=False).success for e in range(episodes)
    ]
    env.close()
    return float(np.mean(wins))


def controller_report(
    episodes: int = 50, seed: int = 0, workers: int = 1, noise: PerlinNoiseConfig = PerlinNoiseConfig()
) -> list[ReportRow]:
    """Success rates, clean and with ``noise``, of every controller on every env of :data:`REPORT_PAIRS`."""
    jobs = [(c, e, n) for c, envs in REPORT_PAIRS.items() for e in envs for n in (None, noise)]
    args = [(c, e, episodes, seed, n) for c, e, n in jobs]
    if workers <= 1:
        rates = [success_rate(*a) for a in args]
    else:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            rates = list(pool.map(success_rate, *zip(*args, strict=True)))
    by_job = dict(zip(jobs, rates, strict=True))
    return [
        ReportRow(c, e, by_job[(c, e, None)], by_job[(c, e, noise)], episodes)
        for c, envs in REPORT_PAIRS.items()
        for e in envs
    ]


def format_report(rows: list[ReportRow]) -> str:
    """The report as a fixed-width table."""
    lines = [f"{'controller':20s} {'env':30s} {'clean':>7s} {'noisy':>7s}", "-" * 67]
    for row in rows:
        lines.append(f"{row.controller:20s} {row.env_id:30s} {row.success_clean:7.0%} {row.success_noisy:7.0%}")
    lines.append(f"({rows[0].episodes} seeded episodes per cell; success = task solved at the episode's last step)")
    return "\n".join(lines)
