"""``reskill quickstart``: the main job, ReSkill on Slippery Push from the shipped skills, with its
learning curve (over the committed seeds' band, :mod:`~reskill_rl.analysis.seed_bands`) and a video
of the final policy."""

from __future__ import annotations

import argparse
import os

from reskill_rl.cli.train import fastest_workers

QUICKSTART_ENV_STEPS = 500_000
"""The quickstart's budget: about 9 minutes on 2 cores (300k steps took 5.2 min, docs/agent.md)."""


def add_parser(commands: argparse._SubParsersAction) -> None:
    quick = commands.add_parser("quickstart", help="the main job: ReSkill on Slippery Push, curve and video (~15 min)")
    quick.add_argument("--env-steps", type=int, default=QUICKSTART_ENV_STEPS)
    quick.add_argument("--seed", type=int, default=0)
    quick.add_argument("--out", default=None, help="run folder (default runs/quickstart/<time>)")
    quick.add_argument("--workers", type=int, default=None, help="collector processes (default: one per core)")
    quick.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import time

    import torch

    from reskill_rl.analysis.seed_bands import plot_against_seeds
    from reskill_rl.analysis.video import write_gif
    from reskill_rl.cli.recipes import recipe
    from reskill_rl.training.reskill import load_agent, record_episode
    from reskill_rl.training.reskill_config import ReSkillConfig

    torch.set_num_threads(1)
    out = args.out or os.path.join("runs", "quickstart", time.strftime("%Y%m%d-%H%M%S"))
    settings = dict(
        env_steps=args.env_steps,
        seed=args.seed,
        eval_every=max(1, args.env_steps // 15),
        checkpoint_every=args.env_steps,
    )
    workers = args.workers or fastest_workers(ReSkillConfig.for_task("slippery_push", **settings))
    config = ReSkillConfig.for_task("slippery_push", **settings, workers=workers)
    print(f"ReSkill on Slippery Push from the shipped block skills: {config.env_steps} env steps into {out}")
    summary = recipe("reskill").train(config, out)
    curve = plot_against_seeds(
        out,
        os.path.join(out, "learning_curve.png"),
        config.to_dict(),
        config.method,
        "ReSkill",
        title=f"Slippery Push, seed {config.seed}",
    )
    agent, skill_model, config, _ = load_agent(out)
    frames, success = record_episode(agent, skill_model, config, seed=args.seed + 7)
    video = write_gif(frames, os.path.join(out, "final_policy.gif"))
    print(
        f"success {summary['final_success_rate']:.2f} (best {summary['best_success_rate']:.2f}) "
        f"in {summary['wall_time_s'] / 60:.1f} min"
    )
    print(f"learning curve: {curve}")
    print(f"final policy ({'solved' if success else 'not solved'}): {video}")
    return 0
