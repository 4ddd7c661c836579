"""The ``reskill`` command. Each subcommand parses its arguments and calls library code."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence


def _envs(args: argparse.Namespace) -> int:
    from reskill_rl.envs.params import HORIZON
    from reskill_rl.envs.registration import TASKS, env_class

    rows = [("id", "state", "obs+goal", "horizon", "what changes from the data-collection scene", "overrides")]
    for env_id, (_, horizon) in TASKS.items():
        task = env_class(env_id)
        layout = task.layout
        overrides = ", ".join(["horizon", *task.params])
        rows.append((env_id, str(layout.state_dim), f"{layout.obs_dim}+3", str(horizon), task.summary, overrides))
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


def _noise_from_args(args: argparse.Namespace):
    from reskill_rl.controllers.noise import PerlinNoiseConfig

    if args.no_noise:
        return None
    return PerlinNoiseConfig(
        amplitude=args.noise_amplitude,
        time_scale=args.noise_time_scale,
        octaves=args.noise_octaves,
        random_offset=args.noise_random_offset,
    )


def _add_noise_args(parser: argparse.ArgumentParser) -> None:
    from reskill_rl.controllers.noise import PerlinNoiseConfig

    default = PerlinNoiseConfig()
    group = parser.add_argument_group("Perlin noise on the position actions (defaults: the reference's)")
    group.add_argument("--noise-amplitude", type=float, default=default.amplitude)
    group.add_argument("--noise-time-scale", type=float, default=default.time_scale, help="noise input per step")
    group.add_argument("--noise-octaves", type=int, default=default.octaves)
    group.add_argument("--noise-random-offset", action="store_true", help="start each trajectory at a random noise point")
    group.add_argument("--no-noise", action="store_true", help="clean controllers")


def _collect(args: argparse.Namespace) -> int:
    from reskill_rl.data.collect import CollectConfig, collect

    config = CollectConfig(
        env_id=args.env,
        controllers=tuple(name.strip() for name in args.controllers.split(",") if name.strip()),
        episodes=args.episodes,
        seed=args.seed,
        shard_size=args.shard_size,
        min_length=args.skill_horizon + 1,
        noise=_noise_from_args(args),
    )
    manifest = collect(config, args.out, workers=args.workers, resume=args.resume)
    counts = manifest["counts"]
    print(f"wrote {args.out}: {counts['kept']} of {counts['attempted']} trajectories kept, {counts['steps']} steps")
    for name, c in counts["controllers"].items():
        print(f"  {name}: {c['attempted']} episodes, {c['successes']} successes, {c['kept']} kept")
    return 0


def _controllers(args: argparse.Namespace) -> int:
    from reskill_rl.analysis.controller_report import controller_report, format_report

    noise = _noise_from_args(args)
    if noise is None:
        raise SystemExit("reskill controllers compares clean and noisy controllers; drop --no-noise")
    print(format_report(controller_report(args.episodes, args.seed, args.workers, noise)))
    return 0


def _train_skills(args: argparse.Namespace) -> int:
    import yaml

    from reskill_rl.training.skills import MODEL, SkillTrainingConfig, train_skills

    values = {}
    if args.config:
        try:
            values = yaml.safe_load(open(args.config)) or {}
        except (OSError, yaml.YAMLError) as error:
            raise ValueError(f"cannot read the config {args.config}: {error}") from error
    if args.steps is not None:
        values["steps"] = args.steps
    config = SkillTrainingConfig.from_dict(values, source=args.config or "defaults")
    metrics = train_skills(config, args.data, args.out, resume=args.resume, logger=args.logger)
    print(f"wrote {args.out}/{MODEL}: validation reconstruction MSE {metrics['loss_reconstruction']:.5f}, prior NLL {metrics['prior_nll']:.3f}")
    print(f"pictures: {args.out}/reconstruction.png, {args.out}/prior_skills.png")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="reskill", description="Residual Skill Policies on TorchRL and MuJoCo.")
    commands = parser.add_subparsers(dest="command", required=True)
    envs = commands.add_parser("envs", help="list the registered tasks: state size, horizon, what changes")
    envs.add_argument("-v", "--verbose", action="store_true", help="also list each task's overrides")
    envs.set_defaults(run=_envs)

    workers_default = max(1, os.cpu_count() or 1)
    collect = commands.add_parser("collect", help="collect scripted demonstrations into a sharded dataset")
    collect.add_argument("--env", required=True, help="data-collection env id, e.g. reskill/FetchBlockSkills-v0")
    collect.add_argument("--controllers", required=True, help="comma-separated: push,pick_place or hook")
    collect.add_argument("--episodes", type=int, default=40_000)
    collect.add_argument("--out", required=True, help="dataset folder")
    collect.add_argument("--workers", type=int, default=workers_default, help="worker processes (default: all cores)")
    collect.add_argument("--seed", type=int, default=0)
    collect.add_argument("--shard-size", type=int, default=200, help="episodes per shard, the unit of --resume")
    collect.add_argument("--skill-horizon", type=int, default=10, help="trajectories longer than this are kept")
    collect.add_argument("--resume", action="store_true", help="finish a dataset a killed run left incomplete")
    _add_noise_args(collect)
    collect.set_defaults(run=_collect)

    report = commands.add_parser("controllers", help="success of each controller, clean and noisy, on every task")
    report.add_argument("--episodes", type=int, default=50, help="seeded episodes per table cell")
    report.add_argument("--seed", type=int, default=0)
    report.add_argument("--workers", type=int, default=workers_default)
    _add_noise_args(report)
    report.set_defaults(run=_controllers)

    skills = commands.add_parser("train-skills", help="train the skill VAE and its real NVP prior on a dataset")
    skills.add_argument("--data", required=True, help="a dataset folder made by reskill collect")
    skills.add_argument("--out", required=True, help="run folder (checkpoints, logs, pictures)")
    skills.add_argument("--steps", type=int, default=None, help="optimiser steps (overrides the config)")
    skills.add_argument("--config", default=None, help="yaml of SkillTrainingConfig fields, e.g. recipes/skills_block.yaml")
    skills.add_argument("--resume", action="store_true", help="continue a run from its last checkpoint")
    skills.add_argument("--logger", choices=("csv", "wandb"), default="csv", help="wandb runs offline")
    skills.set_defaults(run=_train_skills)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, FileExistsError, FileNotFoundError) as error:
        # Bad input: say what and where, without a traceback.
        print(f"reskill {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
