"""The ``reskill`` command: one module per subcommand, each with ``add_parser(commands)`` (its
arguments, parsed without importing torch or MuJoCo) and ``run(args)`` (the call into library
code, which imports them)."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from reskill_rl.cli import (
    bench,
    collect,
    compare,
    controllers,
    envs,
    evaluate,
    explore,
    export,
    quickstart,
    sweep,
    train,
    train_skills,
)

COMMANDS = (
    envs,
    collect,
    controllers,
    train_skills,
    train,
    evaluate,
    export,
    compare,
    sweep,
    quickstart,
    explore,
    bench,
)
"""The subcommands' modules, in the order ``reskill --help`` lists them."""

TRACEBACK_ENV = "RESKILL_TRACEBACK"
"""Set this environment variable to 1 to see the traceback of an error instead of its one line."""


def build_parser() -> argparse.ArgumentParser:
    """The ``reskill`` command's parser: one subcommand per job, each with its ``run`` function."""
    parser = argparse.ArgumentParser(prog="reskill", description="Residual Skill Policies on TorchRL and MuJoCo.")
    commands = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command. An error ends in one line on stderr, ``reskill CMD: error: ...``, and exit
    status 2 for bad input (a value, a file, a folder, a checkpoint) or 1 for a failure while
    running (a full disk, a dead worker, anything unforeseen); Ctrl-C exits with 130, and a
    ``reskill train`` stopped on request (``--time-limit``, SIGTERM) after its checkpoint with 3."""
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except KeyboardInterrupt:
        print(f"reskill {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as error:
        if os.environ.get(TRACEBACK_ENV) == "1":
            raise
        bad_input = isinstance(error, (ValueError, TypeError, FileExistsError, FileNotFoundError, NotADirectoryError))
        skill_model = sys.modules.get("reskill_rl.modules.skill_model")  # loaded if a skill checkpoint was read:
        if skill_model is not None:  # not imported here, so a refusal before torch loads stays quick
            bad_input = bad_input or isinstance(error, skill_model.SkillCheckpointError)
        text = " ".join(str(error).split()) or "(no message)"
        if not bad_input:
            text = f"{type(error).__name__}: {text} ({TRACEBACK_ENV}=1 shows the traceback)"
        print(f"reskill {args.command}: error: {text}", file=sys.stderr)
        return 2 if bad_input else 1
