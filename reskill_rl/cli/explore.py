"""``reskill explore``: the share of exploration steps that manipulate the object, per strategy
(the paper's Table 1 and Figure 7)."""

from __future__ import annotations

import argparse


def add_parser(commands: argparse._SubParsersAction) -> None:
    explore = commands.add_parser(
        "explore", help="share of exploration steps that manipulate the object, per strategy (Table 1, Figure 7)"
    )
    explore.add_argument(
        "--env", default="reskill/FetchBlockSkills-v0", help="a reskill env id (default: the block collection env)"
    )
    explore.add_argument("--steps", type=int, default=20_000, help="env steps per strategy (the paper's 20k)")
    explore.add_argument(
        "--strategies",
        default="skill_prior,skill_space,behaviour_prior,gaussian",
        help="comma-separated subset of skill_prior,skill_space,behaviour_prior,gaussian",
    )
    explore.add_argument("--out", required=True, help="folder for exploration.csv, exploration.md and exploration.png")
    explore.add_argument("--seed", type=int, default=0, help="episode i starts from reset(seed + i) for every strategy")
    explore.add_argument(
        "--skills", default=None, help="skill model: a shipped name or a skills.pt (default: the env family's)"
    )
    explore.add_argument(
        "--behaviour-prior", default=None, help="a shipped behaviour prior (behaviour_block) or a behaviour_prior.pt"
    )
    explore.add_argument(
        "--interaction",
        choices=("any", "contact", "moved"),
        default="any",
        help="what counts: contact (gripper touches an object), moved (an object moves > --move-threshold "
        "in the step) or any (either; default)",
    )
    explore.add_argument("--objects", default="object0", help="comma-separated body names of the relevant objects")
    explore.add_argument(
        "--move-threshold", type=float, default=1e-3, help="displacement in one step that counts as moving (m)"
    )
    explore.add_argument("--figure-starts", type=int, default=3, help="start states in the trajectory figure")
    explore.add_argument("--figure-rollouts", type=int, default=6, help="episodes per start state in the figure")
    explore.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from reskill_rl.analysis.exploration import FIGURE, TABLE_CSV, TABLE_MD, StudyConfig, format_table, run_study

    torch.set_num_threads(1)  # batch-1 networks between simulator steps
    config = StudyConfig(
        env_id=args.env,
        steps=args.steps,
        strategies=tuple(name.strip() for name in args.strategies.split(",") if name.strip()),
        seed=args.seed,
        skills=args.skills,
        behaviour_prior=args.behaviour_prior,
        interaction=args.interaction,
        objects=tuple(name.strip() for name in args.objects.split(",") if name.strip()),
        move_threshold=args.move_threshold,
        figure_starts=args.figure_starts,
        figure_rollouts=args.figure_rollouts,
    )
    rows = run_study(config, args.out)
    print(format_table(rows, config.interaction))
    print(f"wrote {args.out}/{TABLE_CSV}, {args.out}/{TABLE_MD}, {args.out}/{FIGURE}")
    return 0
