"""Raw gymnasium step rate of every reskill task beside gymnasium-robotics' own FetchPush-v4.

Run: ``python benchmarks/env_steps.py [--steps 3000]``. Random actions, one process, episodes
reset at their time limit (resets are included, as in real use). Prints steps/s and the ratio
to FetchPush-v4 measured in the same run; the baseline is measured before and after the tasks
and averaged, to damp drift on a shared machine.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import gymnasium_robotics
import numpy as np

import reskill_rl  # noqa: F401  (registers the ids)
from reskill_rl.envs.registration import TASKS


def steps_per_second(env_id: str, steps: int, seed: int = 0) -> float:
    env = gym.make(env_id)
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(steps, 4)).astype(np.float32)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    gym.register_envs(gymnasium_robotics)
    before = steps_per_second("FetchPush-v4", args.steps)
    rates = {env_id: steps_per_second(env_id, args.steps) for env_id in TASKS}
    baseline = (before + steps_per_second("FetchPush-v4", args.steps)) / 2
    print(f"{'env':30s} {'steps/s':>8s} {'ratio':>6s}")
    print(f"{'FetchPush-v4 (baseline)':30s} {baseline:8.0f} {1.0:6.2f}")
    for env_id, rate in rates.items():
        print(f"{env_id:30s} {rate:8.0f} {rate / baseline:6.2f}")


if __name__ == "__main__":
    main()
