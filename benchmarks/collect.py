"""Demonstration collection throughput against the raw env step rate, measured in one run.

Run: ``python benchmarks/collect.py [--episodes 600] [--env reskill/FetchBlockSkills-v0]``.

Prints, for 1 and 2 workers: env steps per second of wall time (worker start-up included), the
steady per-worker rate (each shard's own timing, start-up excluded), and their ratios to the raw
``gymnasium`` step rate of the same env with random actions in this process. Targets (issue 3):
per-worker >= 0.85 of raw, and 2 workers >= 1.7 x 1 worker.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import reskill_rl  # noqa: F401
from reskill_rl.data.collect import CollectConfig, collect

CONTROLLERS = {"reskill/FetchBlockSkills-v0": ("push", "pick_place"), "reskill/FetchHookSkills-v0": ("hook",)}


def raw_steps_per_second(env_id: str, steps: int = 4000) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, 4))
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def collection_rates(env_id: str, episodes: int, workers: int) -> tuple[float, float, float]:
    """(wall steps/s, steady steps/s per worker, wall seconds) of one collection."""
    config = CollectConfig(env_id, CONTROLLERS[env_id], episodes=episodes, shard_size=max(10, episodes // (8 * workers)))
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        manifest = collect(config, Path(tmp) / "data", workers=workers, progress=False)
        wall = time.perf_counter() - start
    counts = manifest["counts"]
    return counts["env_steps"] / wall, counts["env_steps"] / counts["seconds"], wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="reskill/FetchBlockSkills-v0", choices=sorted(CONTROLLERS))
    parser.add_argument("--episodes", type=int, default=600, help="episodes per worker")
    args = parser.parse_args()
    raw = raw_steps_per_second(args.env)
    print(f"raw {args.env} step: {raw:.0f} steps/s (1 process)")
    print(f"{'workers':>7s} {'wall steps/s':>13s} {'vs raw':>7s} {'per worker':>11s} {'vs raw':>7s} {'wall s':>7s}")
    one = None
    for workers in (1, 2):
        wall_rate, steady, seconds = collection_rates(args.env, args.episodes * workers, workers)
        one = one or wall_rate
        print(f"{workers:7d} {wall_rate:13.0f} {wall_rate / (raw * workers):7.2f} {steady:11.0f} {steady / raw:7.2f} {seconds:7.1f}")
    print(f"2 workers / 1 worker (wall): {wall_rate / one:.2f}x")


if __name__ == "__main__":
    main()
