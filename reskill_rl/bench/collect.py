"""Stage ``collect``: demonstration collection (:func:`reskill_rl.data.collect.collect`) in env steps/s.

The baseline is the raw ``gymnasium`` step on the *same* work: the collected trajectories'
actions replayed open-loop from their reset seeds, so the simulator meets the same contacts and
only the controllers, the noise and the bookkeeping are missing. Each round collects with one
worker (in this process), replays that dataset, then collects with all workers (spawned
processes, start-up included in the wall time); the all-worker baseline is the replay rate times
the number of workers.
"""

from __future__ import annotations

import os
import shutil
import statistics
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np

from reskill_rl.bench.timing import Rates, paired_ratio, result_row, rounds, timed
from reskill_rl.data.collect import CollectConfig, collect
from reskill_rl.data.dataset import load_steps
from reskill_rl.envs.registration import register_envs

CONTROLLERS = {"reskill/FetchBlockSkills-v0": ("push", "pick_place"), "reskill/FetchHookSkills-v0": ("hook",)}
"""Data-collection env -> the controllers its dataset is collected with."""

ENV = "reskill/FetchBlockSkills-v0"


def replay(root: Path) -> tuple[int, float]:
    """Replay a dataset's trajectories on a fresh env (reset from each seed, then its actions);
    returns (env steps, seconds)."""
    manifest, steps, trajectories = load_steps(root)
    register_envs()
    env = gym.make(manifest["config"]["env_id"])
    actions = steps["actions"].numpy().astype(np.float64)
    episodes = list(zip(*(trajectories[k].tolist() for k in ("start", "length", "reset_seed")), strict=True))

    def run() -> None:
        for first, length, seed in episodes:
            env.reset(seed=seed)
            for action in actions[first : first + length]:
                env.step(action)

    _, seconds = timed(run)
    env.close()
    return int(trajectories["length"].sum()), seconds


def collection(env_id: str, episodes: int, workers: int, root: Path) -> tuple[int, float, float]:
    """Collect ``episodes`` into ``root``: (env steps, wall seconds, worker seconds summed over
    shards, which excludes start-up and writing)."""
    config = CollectConfig(
        env_id, CONTROLLERS[env_id], episodes=episodes, shard_size=max(10, episodes // (8 * workers))
    )
    manifest, wall = timed(lambda: collect(config, root, workers=workers, progress=False))
    counts = manifest["counts"]
    return counts["env_steps"], wall, counts["seconds"]


def bench_collect(
    budget_s: float, min_rounds: int = 3, episodes: int = 40, workers: int | None = None, env_id: str = ENV
) -> dict[str, dict]:
    """Rows ``collect[workers=1]`` and ``collect`` (all ``workers``, default every core; only the
    latter when that is 1). ``episodes`` per worker per round."""
    workers = workers or os.cpu_count() or 1
    counts = (1, workers) if workers > 1 else (1,)
    wall = {w: Rates() for w in counts}
    steady = {w: Rates() for w in counts}
    idle = {w: [] for w in counts}  # wall seconds minus each worker's collecting seconds
    raw = Rates()
    with tempfile.TemporaryDirectory(prefix="reskill-bench-") as tmp:
        collection(env_id, 5, 1, Path(tmp) / "warm-up")
        for index in rounds(budget_s, min_rounds):
            for w in counts:
                root = Path(tmp) / f"round{index}-w{w}"
                steps, seconds, busy = collection(env_id, episodes * w, w, root)
                wall[w].add(steps, seconds)
                steady[w].add(steps / w, busy / w)  # per worker
                idle[w].append(seconds - busy / w)
                if w == 1:
                    raw.add(*replay(root))
                shutil.rmtree(root)
    rows = {
        "collect[workers=1]" if workers > 1 else "collect": _row(env_id, wall[1], steady[1], raw, idle[1], 1, episodes)
    }
    if workers > 1:
        rows["collect"] = _row(env_id, wall[workers], steady[workers], raw, idle[workers], workers, episodes)
        rows["collect"]["speedup_vs_1_worker"] = statistics.median(
            a / b for a, b in zip(wall[workers].values, wall[1].values, strict=True)
        )
    return rows


def _row(env_id: str, wall: Rates, steady: Rates, raw: Rates, idle: list[float], workers: int, episodes: int) -> dict:
    """A collect row: the wall rate vs ``raw x workers``; the steady per-worker rate
    (shards' own timings) vs ``raw``; ``not_collecting_s``, the seconds of a round's wall time that a
    worker spent not collecting (spawn and imports, writing shards, waiting for the last shard)."""
    return result_row(
        wall,
        Rates([rate * workers for rate in raw.values]),
        f"raw replay x {workers}",
        workers=workers,
        episodes_per_worker=episodes,
        steady_per_worker_steps_per_s=steady.median,
        steady_ratio=paired_ratio(steady, raw),
        not_collecting_s=statistics.median(idle),
        env=env_id,
    )
