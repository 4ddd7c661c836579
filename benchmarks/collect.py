"""Demonstration collection throughput against the raw env step rate, measured in one run.

Run: ``python benchmarks/collect.py [--episodes 600] [--rounds 1] [--env reskill/FetchBlockSkills-v0]``.

The ``collect`` stage of ``reskill bench`` (:mod:`reskill_rl.bench.collect`) with larger
collections: for 1 worker and all cores, env steps per second of wall time (worker start-up
included), the steady per-worker rate (each shard's own timing, start-up excluded), and their
ratios to the raw ``gymnasium`` step rate measured in this process on the *same* work: the
collected trajectories' actions replayed open-loop from their reset seeds. Targets (issue 3):
per-worker >= 0.85 of raw, and 2 workers >= 1.7 x 1 worker.
"""

from __future__ import annotations

import argparse

import torch

from reskill_rl.bench.collect import CONTROLLERS, bench_collect


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="reskill/FetchBlockSkills-v0", choices=sorted(CONTROLLERS))
    parser.add_argument("--episodes", type=int, default=600, help="episodes per worker per round")
    parser.add_argument(
        "--rounds", type=int, default=1, help="rounds (1 worker, replay, all workers); medians are printed"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = bench_collect(0.0, args.rounds, episodes=args.episodes, env_id=args.env)
    raw = rows[next(iter(rows))]["baseline_steps_per_s"]
    print(f"raw {args.env} step, replaying the collected actions: {raw:.0f} steps/s (1 process)")
    print(
        f"{'workers':>7s} {'wall steps/s':>13s} {'vs raw':>7s} {'per worker':>11s} {'vs raw':>7s} "
        f"{'not collecting s':>17s}"
    )
    for row in rows.values():
        print(
            f"{row['workers']:7d} {row['steps_per_s']:13.0f} {row['ratio']:7.2f} "
            f"{row['steady_per_worker_steps_per_s']:11.0f} {row['steady_ratio']:7.2f} {row['not_collecting_s']:17.1f}"
        )
    if "speedup_vs_1_worker" in rows.get("collect", {}):
        print(f"{rows['collect']['workers']} workers / 1 worker (wall): {rows['collect']['speedup_vs_1_worker']:.2f}x")


if __name__ == "__main__":
    main()
