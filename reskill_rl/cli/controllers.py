"""``reskill controllers``: each controller's success, clean and noisy, on every task (or, with
``--env reskill/FrankaKitchen-v0``, each kitchen sub-task controller from the task's start state)."""

from __future__ import annotations

import argparse
import os

from reskill_rl.cli.collect import add_noise_args, noise_from_args


def add_parser(commands: argparse._SubParsersAction) -> None:
    workers_default = max(1, os.cpu_count() or 1)
    report = commands.add_parser("controllers", help="success of each controller, clean and noisy, on every task")
    report.add_argument(
        "--env",
        default=None,
        help="reskill/FrankaKitchen-v0: each kitchen sub-task controller from the task's start state "
        "(default: the Fetch controllers on their tasks)",
    )
    report.add_argument("--episodes", type=int, default=50, help="seeded episodes per table cell")
    report.add_argument("--seed", type=int, default=0)
    report.add_argument("--workers", type=int, default=workers_default)
    add_noise_args(report)
    report.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from reskill_rl.analysis.controller_report import (
        KITCHEN_ENV,
        KITCHEN_SUCCESS,
        controller_report,
        format_report,
        kitchen_report,
    )

    noise = noise_from_args(args)
    if noise is None:
        raise SystemExit("reskill controllers compares clean and noisy controllers; drop --no-noise")
    if args.env not in (None, KITCHEN_ENV):
        raise ValueError(f"--env takes {KITCHEN_ENV} (or nothing, for the Fetch tasks), got {args.env!r}")
    if args.env == KITCHEN_ENV:
        print(format_report(kitchen_report(args.episodes, args.seed, args.workers, noise), KITCHEN_SUCCESS))
    else:
        print(format_report(controller_report(args.episodes, args.seed, args.workers, noise)))
    return 0
