"""``reskill export``: a trained ReSkill run's policy as one ``torch.export`` program, which
:mod:`reskill_rl.deploy` loads and steps without the training stack (``docs/deploy.md``)."""

from __future__ import annotations

import argparse


def add_parser(commands: argparse._SubParsersAction) -> None:
    export = commands.add_parser(
        "export", help="a ReSkill run's policy as one torch.export program, to run without the training stack"
    )
    export.add_argument("run_dir", metavar="RUN", help="a run folder of reskill train (ReSkill or its ablations)")
    export.add_argument("--out", required=True, help="the program's file, e.g. policy.pt2 (written atomically)")
    export.add_argument(
        "--stochastic",
        action="store_true",
        help="the sampling policy: the program takes standard-normal noise for g and the residual as two more "
        "inputs (zeros give the deterministic policy); default the deterministic one",
    )
    export.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from reskill_rl.training.export import export_run

    torch.set_num_threads(1)
    path, record = export_run(args.run_dir, args.out, stochastic=args.stochastic)
    print(
        f"{record['task']}, {record['method']} at {record['env_steps']} env steps (residual weight "
        f"{record['residual_weight']:.2f}), skills of {record['skill_length']} steps: {record['signature']}, "
        f"written to {path}"
    )
    return 0
