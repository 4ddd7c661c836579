"""Franka Kitchen's env step rate, raw and through the skill env, beside gymnasium-robotics' FetchPush-v4.

Run: ``python benchmarks/kitchen_steps.py [--rounds 5]``. Each round times, back to back so that
noise from other processes hits all of them: FetchPush-v4 raw and ``reskill/FrankaKitchen-v0`` raw
(:class:`reskill_rl.bench.envs.RawStepper`: random actions, resets at the time limit), then a
``SkillEnv`` of 8 kitchen envs (what ``reskill train --task kitchen`` uses) running 4 skills per
env with a fresh residual policy. Prints the median env steps/s of each and the median per-round
ratios (kitchen raw / FetchPush raw, skill env / kitchen raw), in the style of ``reskill bench``.

The skill model is an untrained ``SkillModel(59, 9, H=10)``: its decoder and prior cost what a
trained one's do (the same networks). Its actions are near zero, where the raw side's are random.
"""

from __future__ import annotations

import argparse

import torch

from reskill_rl.bench.envs import REFERENCE, RawStepper
from reskill_rl.bench.timing import Rates, paired_ratio, timed

KITCHEN = "reskill/FrankaKitchen-v0"
NUM_ENVS, SKILLS = 8, 4


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=280, help="raw steps per env per round")
    args = parser.parse_args()
    torch.set_num_threads(1)
    from reskill_rl.agent.skill_env import SkillEnv
    from reskill_rl.modules import SkillModel
    from reskill_rl.training.reskill import Agent
    from reskill_rl.training.reskill_config import ReSkillConfig

    torch.manual_seed(0)
    model = SkillModel(59, action_dim=9, horizon=10)
    residual = Agent(model, ReSkillConfig.for_task("kitchen")).residual
    skill_env = SkillEnv(KITCHEN, model, residual, num_envs=NUM_ENVS, seed=0)
    reference, kitchen = RawStepper(REFERENCE), RawStepper(KITCHEN)

    def skills() -> tuple[int, float]:
        before = skill_env.env_steps
        _, seconds = timed(lambda: skill_env.rollout(SKILLS, break_when_any_done=False))
        return skill_env.env_steps - before, seconds

    reference(50), kitchen(50), skills()  # warm-up
    rates = {name: Rates() for name in ("fetch", "kitchen", "skill_env")}
    for _ in range(args.rounds):
        rates["fetch"].add(args.steps, reference(args.steps))
        rates["kitchen"].add(args.steps, kitchen(args.steps))
        rates["skill_env"].add(*skills())
    print(f"{'row':44s} {'env steps/s':>11s} {'baseline':>16s} {'ratio':>6s}")
    print(f"{REFERENCE + ' raw':44s} {rates['fetch'].median:11.0f}")
    print(
        f"{KITCHEN + ' raw':44s} {rates['kitchen'].median:11.0f} {REFERENCE + ' raw':>16s} "
        f"{paired_ratio(rates['kitchen'], rates['fetch']):6.2f}"
    )
    print(
        f"{f'SkillEnv, {NUM_ENVS} kitchen envs':44s} {rates['skill_env'].median:11.0f} {'kitchen raw':>16s} "
        f"{paired_ratio(rates['skill_env'], rates['kitchen']):6.2f}"
    )
    skill_env.close()


if __name__ == "__main__":
    main()
