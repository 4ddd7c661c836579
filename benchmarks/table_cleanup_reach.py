"""How high the untrained ReSkill agent carries the block near Table Cleanup's tray, per exploration setting.

    python benchmarks/table_cleanup_reach.py --skills block --episodes 160

For each setting (residual off; the residual fully gated in with its std and the correlation of
its noise over a skill's steps), the untrained agent of the Table Cleanup recipe runs the same
seeded episodes and ``reskill_rl.analysis.tray_reach`` reports the block's lift (percentiles, cm),
how often it comes over the tray, how often its bottom clears the rim there, and how many
episodes see a reward. The table is what docs/agent.md quotes.
"""

from __future__ import annotations

import argparse
import math

import torch

from reskill_rl.analysis.tray_reach import tray_reach
from reskill_rl.modules import load_skill_model
from reskill_rl.training.reskill import Agent, make_skill_env, skills_path
from reskill_rl.training.reskill_config import ReSkillConfig

SETTINGS = {
    "residual off": dict(residual=False),
    "iid std 0.2": dict(ll={"init_log_std": math.log(0.2)}),
    "held std 0.2": dict(ll={"init_log_std": math.log(0.2)}, residual_noise_correlation=1.0),
    "AR 0.9 std 0.2": dict(ll={"init_log_std": math.log(0.2)}, residual_noise_correlation=0.9),
    "iid std 0.6": dict(ll={"init_log_std": math.log(0.6)}),
    "held std 0.6": dict(ll={"init_log_std": math.log(0.6)}, residual_noise_correlation=1.0),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--skills", default="block", help="shipped skill model name or path")
    parser.add_argument("--episodes", type=int, default=160)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--task", default="table_cleanup")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = []
    for name, overrides in SETTINGS.items():
        torch.manual_seed(args.seed)
        config = ReSkillConfig.for_task(args.task, skills=args.skills, **overrides)
        skill_model, _ = load_skill_model(skills_path(config))
        agent = Agent(skill_model, config)
        agent.residual.gate.set_env_steps(10**9)  # fully gated in (w = 1), as after 20k steps
        env = make_skill_env(config, skill_model, agent.residual, args.seed)
        try:
            rows.append((name, tray_reach(env, agent.policy, args.episodes, args.seed).summary()))
        finally:
            env.close()
    columns = [
        "lift_p50_cm",
        "lift_p95_cm",
        "lift_max_cm",
        "near_tray",
        "near_lift_p95_cm",
        "near_lift_max_cm",
        "clears_rim",
        "rewarded_episodes",
        "success",
    ]
    print(
        f"skills {args.skills}, {rows[0][1]['episodes']} episodes per setting; "
        f"the block's centre must rise {rows[0][1]['lift_to_clear_cm']:.1f} cm to clear the rim\n"
    )
    print("| setting | " + " | ".join(columns) + " |")
    print("|---|" + "---|" * len(columns))
    for name, summary in rows:
        print(f"| {name} | " + " | ".join(f"{summary[c]:.2f}" for c in columns) + " |")


if __name__ == "__main__":
    main()
