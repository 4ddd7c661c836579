"""``reskill envs``: the registered tasks, their state sizes, horizons and overrides."""

from __future__ import annotations

import argparse


def add_parser(commands: argparse._SubParsersAction) -> None:
    envs = commands.add_parser("envs", help="list the registered tasks: state size, horizon, what changes")
    envs.add_argument("-v", "--verbose", action="store_true", help="also list each task's overrides")
    envs.add_argument(
        "--names",
        choices=("train", "figure5"),
        default=None,
        help="print only task names, space-separated, in table order: those of reskill train --task (train) "
        "or of the Figure 5 comparison (figure5, the tasks recipes/reproduce_figure5.sh sweeps)",
    )
    envs.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from reskill_rl.envs.params import HORIZON
    from reskill_rl.envs.registration import TASKS, env_class, figure5_task_names, task_names

    if args.names is not None:
        print(" ".join(task_names() if args.names == "train" else figure5_task_names()))
        return 0
    rows = [("id", "state", "obs+goal", "horizon", "what changes from the data-collection scene", "overrides")]
    for env_id, entry in TASKS.items():
        task = env_class(env_id)
        layout = task.layout
        overrides = ", ".join(["horizon", *task.params])
        rows.append(
            (
                env_id,
                str(layout.state_dim),
                f"{layout.obs_dim}+{layout.goal_dim}",
                str(entry.horizon),
                task.summary,
                overrides,
            )
        )
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    for i, row in enumerate(rows):
        print("  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=True)).rstrip())
        if i == 0:
            print("  ".join("-" * width for width in widths))
    if args.verbose:
        print()
        for env_id in TASKS:
            task = env_class(env_id)
            print(env_id)
            print(f"  horizon: {HORIZON.doc}; default {TASKS[env_id].horizon}; {HORIZON.range_text()}")
            for name, param in task.params.items():
                print(f"  {name}: {param.doc}; default {param.default}; {param.range_text()}")
    else:
        print("\n(reskill envs -v lists each override's default and range)")
    return 0
