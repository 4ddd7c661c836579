"""Raw gymnasium step rate of every reskill task beside gymnasium-robotics' own FetchPush-v4.

Run: ``python benchmarks/env_steps.py [--steps 1000] [--rounds 3]``. Random actions, one process,
episodes reset at their time limit (resets are included, as in real use). Each round steps
FetchPush-v4 and then every task for ``--steps`` steps (:class:`reskill_rl.bench.envs.RawStepper`),
so that noise from other processes hits all of them; prints the median steps/s and the median
per-round ratio to FetchPush-v4. ``reskill bench`` runs the same for Slippery Push (``env_raw``).
"""

from __future__ import annotations

import argparse

from reskill_rl.bench.envs import REFERENCE, RawStepper
from reskill_rl.bench.timing import Rates, paired_ratio
from reskill_rl.envs.registration import TASKS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="steps per env per round")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    steppers = {env_id: RawStepper(env_id) for env_id in (REFERENCE, *TASKS)}
    rates = {env_id: Rates() for env_id in steppers}
    for stepper in steppers.values():
        stepper(100)  # warm-up
    for _ in range(args.rounds):
        for env_id, stepper in steppers.items():
            rates[env_id].add(args.steps, stepper(args.steps))
    print(f"{'env':30s} {'steps/s':>8s} {'ratio':>6s}")
    print(f"{REFERENCE + ' (baseline)':30s} {rates[REFERENCE].median:8.0f} {1.0:6.2f}")
    for env_id in TASKS:
        print(f"{env_id:30s} {rates[env_id].median:8.0f} {paired_ratio(rates[env_id], rates[REFERENCE]):6.2f}")


if __name__ == "__main__":
    main()
