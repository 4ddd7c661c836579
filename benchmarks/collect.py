"""Demonstration collection throughput against the raw env step rate, measured in one run.

Run: ``python benchmarks/collect.py [--episodes 600] [--env reskill/FetchBlockSkills-v0]``.

Prints, for 1 and 2 workers: env steps per second of wall time (worker start-up included), the
steady per-worker rate (each shard's own timing, start-up excluded), and their ratios to the raw
``gymnasium`` step rate measured in this process on the *same* work: the collected trajectories'
actions replayed open-loop from their reset seeds, so the simulator meets the same contacts and
only the controllers, the noise and the bookkeeping are missing. Targets (issue 3): per-worker
>= 0.85 of raw, and 2 workers >= 1.7 x 1 worker.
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
from reskill_rl.data.dataset import load_steps

CONTROLLERS = {"reskill/FetchBlockSkills-v0": ("push", "pick_place"), "reskill/FetchHookSkills-v0": ("hook",)}


def replay_steps_per_second(env_id: str, root: Path) -> float:
    """Raw step rate of the dataset's own trajectories: reset from each seed, replay the actions."""
    _, steps, trajectories = load_steps(root)
    actions = steps["actions"].numpy().astype(np.float64)
    env = gym.make(env_id)
    count, start = 0, time.perf_counter()
    for first, length, seed in zip(*(trajectories[k].tolist() for k in ("start", "length", "reset_seed"))):
        env.reset(seed=seed)
        for action in actions[first : first + length]:
            env.step(action)
        count += length
    return count / (time.perf_counter() - start)


def collection_rates(env_id: str, episodes: int, workers: int, root: Path) -> tuple[float, float, float]:
    """(wall steps/s, steady steps/s per worker, wall seconds) of one collection into ``root``."""
    config = CollectConfig(env_id, CONTROLLERS[env_id], episodes=episodes, shard_size=max(10, episodes // (8 * workers)))
    start = time.perf_counter()
    manifest = collect(config, root, workers=workers, progress=False)
    wall = time.perf_counter() - start
    counts = manifest["counts"]
    return counts["env_steps"] / wall, counts["env_steps"] / counts["seconds"], wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="reskill/FetchBlockSkills-v0", choices=sorted(CONTROLLERS))
    parser.add_argument("--episodes", type=int, default=600, help="episodes per worker")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        results = {w: collection_rates(args.env, args.episodes * w, w, Path(tmp) / f"w{w}") for w in (1, 2)}
        raw = replay_steps_per_second(args.env, Path(tmp) / "w1")
    print(f"raw {args.env} step, replaying the collected actions: {raw:.0f} steps/s (1 process)")
    print(f"{'workers':>7s} {'wall steps/s':>13s} {'vs raw':>7s} {'per worker':>11s} {'vs raw':>7s} {'wall s':>7s}")
    for workers, (wall_rate, steady, seconds) in results.items():
        print(f"{workers:7d} {wall_rate:13.0f} {wall_rate / (raw * workers):7.2f} {steady:11.0f} {steady / raw:7.2f} {seconds:7.1f}")
    print(f"2 workers / 1 worker (wall): {results[2][0] / results[1][0]:.2f}x")


if __name__ == "__main__":
    main()
