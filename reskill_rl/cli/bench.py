"""``reskill bench``: the speed of every stage against the simulator's own, measured in one sitting."""

from __future__ import annotations

import argparse


def add_parser(commands: argparse._SubParsersAction) -> None:
    bench = commands.add_parser(
        "bench", help="speed of every stage against the simulator's own, measured in one sitting"
    )
    bench.add_argument(
        "--quick", action="store_true", help="about a minute (CI, checking a change); the full run takes 5-10"
    )
    bench.add_argument("--json", default=None, help="write the results here (default: print them after the table)")
    bench.add_argument(
        "--stages",
        default=None,
        help="comma-separated subset of env_raw,env_torchrl,skill_env,collect,train,train_async,skills_fit,offpolicy",
    )
    bench.add_argument(
        "--budget-scale",
        type=float,
        default=1.0,
        help="multiply every stage's measuring time (0: the minimum rounds only)",
    )
    bench.add_argument("--min-rounds", type=int, default=3, help="at least this many subject/baseline rounds per stage")
    bench.set_defaults(run=run)


def _sac_learner(state_dim: int, action_dim: int):
    """The SAC recipe's learner at its defaults, for the ``offpolicy`` stage: ``(loss, optimizer,
    target updater, batch_size)``."""
    from torchrl.objectives import SoftUpdate

    from reskill_rl.cli.recipes import recipe
    from reskill_rl.training.sac import make_optimizer

    sac = recipe("sac")
    config = sac.Config()
    loss = sac.SACAgent(state_dim, action_dim, config).make_loss(config)
    return loss, make_optimizer(loss, config.lr), SoftUpdate(loss, tau=config.tau), config.batch_size


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from reskill_rl.bench import format_table, run_bench

    if args.json and not Path(args.json).resolve().parent.is_dir():
        raise FileNotFoundError(f"no folder for --json {args.json}")
    stages = [name.strip() for name in args.stages.split(",") if name.strip()] if args.stages else None
    from reskill_rl.cli.recipes import recipe

    result = run_bench(
        quick=args.quick,
        budget_scale=args.budget_scale,
        min_rounds=args.min_rounds,
        stages=stages,
        train=recipe("reskill").train,
        make_sac=_sac_learner,
    )
    print(format_table(result))
    text = json.dumps(result, indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
        print(f"wrote {args.json}")
    else:
        print(text)
    return 0
