"""``reskill envs``: the registered tasks, their state sizes, horizons and overrides."""

from __future__ import annotations

import argparse


def add_parser(commands: argparse._SubParsersAction) -> None:
    envs = commands.add_parser("envs", help="list the registered tasks: state size, horizon, what changes")
    envs.add_argument("-v", "--verbose", action="store_true", help="also list each task's overrides")
    envs.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from reskill_rl.envs.params import HORIZON
    from reskill_rl.envs.registration import TASKS, env_class

    rows = [("id", "state", "obs+goal", "horizon", "what changes from the data-collection scene", "overrides")]
    for env_id, (_, horizon) in TASKS.items():
        task = env_class(env_id)
        layout = task.layout
        overrides = ", ".join(["horizon", *task.params])
        rows.append(
            (
                env_id,
                str(layout.state_dim),
                f"{layout.obs_dim}+{layout.goal_dim}",
                str(horizon),
                task.summary,
                overrides,
            )
        )
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    for i, row in enumerate(rows):
        print("  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip())
        if i == 0:
            print("  ".join("-" * width for width in widths))
    if args.verbose:
        print()
        for env_id in TASKS:
            task = env_class(env_id)
            print(env_id)
            print(f"  horizon: {HORIZON.doc}; default {TASKS[env_id][1]}; {HORIZON.range_text()}")
            for name, param in task.params.items():
                print(f"  {name}: {param.doc}; default {param.default}; {param.range_text()}")
    else:
        print("\n(reskill envs -v lists each override's default and range)")
    return 0
