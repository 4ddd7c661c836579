"""``reskill compare``: success against env steps per method, one panel per task (Figure 5), and a table."""

from __future__ import annotations

import argparse


def add_parser(commands: argparse._SubParsersAction) -> None:
    compare = commands.add_parser(
        "compare", help="success against env steps per method, one panel per task (Figure 5), and a table"
    )
    compare.add_argument(
        "run_dirs",
        nargs="+",
        metavar="RUN_DIR",
        help="run folders of reskill train (any --algo), or folders holding them; a method's seeds are averaged. "
        "LABEL=PATH files PATH's runs under the method LABEL instead of their algorithm",
    )
    compare.add_argument("--out", required=True, help="the figure (PNG); the markdown table goes beside it (.md)")
    compare.add_argument(
        "--env-steps",
        type=int,
        default=None,
        metavar="N",
        help="compare on the evaluations at or below N env steps (runs trained longer are cut there)",
    )
    compare.add_argument(
        "--success",
        choices=("eval", "train"),
        default="eval",
        help="eval: the deterministic policy's on the seeded evaluation episodes (metrics.csv); train: "
        "the exploring policy's on the training episodes since each evaluation, as the paper's curves",
    )
    compare.add_argument(
        "--bootstrap-reps",
        type=int,
        default=2_000,
        metavar="N",
        help="bootstrap resamples of the final-evaluation statistics (rliable; default 2000)",
    )
    compare.add_argument(
        "--recipe",
        action="append",
        default=[],
        metavar="PATH",
        help="the recipe file of runs made with reskill train --recipe (repeatable)",
    )
    compare.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from reskill_rl.analysis.compare import compare
    from reskill_rl.analysis.learning_curves import SUCCESS, TRAIN_SUCCESS
    from reskill_rl.cli.recipes import config_from_run, load_recipe

    for path in args.recipe:
        load_recipe(path)

    figure, table = compare(
        args.run_dirs,
        args.out,
        config_from_run,
        args.env_steps,
        {"eval": SUCCESS, "train": TRAIN_SUCCESS}[args.success],
        reps=args.bootstrap_reps,
    )
    print(table)
    print(f"\nfigure: {figure}, table: {figure.with_suffix('.md')}")
    return 0
