"""``reskill train-skills``: the skill VAE and its real NVP prior (or the single-step behaviour
prior) on a dataset."""

from __future__ import annotations

import argparse
import os


def add_parser(commands: argparse._SubParsersAction) -> None:
    skills = commands.add_parser(
        "train-skills",
        help="train the skill VAE and its real NVP prior (or --kind behaviour-prior: the single-step "
        "behaviour prior) on a dataset",
    )
    skills.add_argument("--data", required=True, help="a dataset folder made by reskill collect")
    skills.add_argument("--out", required=True, help="run folder (checkpoints, logs, pictures)")
    skills.add_argument("--steps", type=int, default=None, help="optimiser steps (overrides the config)")
    skills.add_argument(
        "--config", default=None, help="yaml of SkillTrainingConfig fields, e.g. recipes/configs/skills/block.yaml"
    )
    skills.add_argument(
        "--kind",
        choices=("skills", "behaviour-prior"),
        default=None,
        help="skills: the skill VAE and its prior (default); behaviour-prior: the single-step real NVP "
        "over actions (PARROT), the exploration study's baseline (overrides the config)",
    )
    skills.add_argument("--resume", action="store_true", help="continue a run from its last checkpoint")
    skills.add_argument("--logger", choices=("csv", "wandb"), default="csv", help="wandb runs offline")
    skills.add_argument(
        "--device",
        default="cpu",
        help="where the model trains: cpu (default), cuda, cuda:N or mps; the data, the closed-loop "
        "rollouts and the saved files stay on the CPU",
    )
    skills.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import yaml

    from reskill_rl.training.skills import MODEL_FILES, SkillTrainingConfig, train_skills

    values = {}
    if args.config:
        try:
            with open(args.config) as file:
                values = yaml.safe_load(file) or {}
        except (OSError, yaml.YAMLError) as error:
            raise ValueError(f"cannot read the config {args.config}: {error}") from error
    if args.steps is not None:
        values["steps"] = args.steps
    if args.kind is not None:
        values["kind"] = args.kind.replace("-", "_")
    config = SkillTrainingConfig.from_dict(values, source=args.config or "defaults")
    from reskill_rl.analysis.skill_plots import draw_skill_pictures

    metrics = train_skills(
        config,
        args.data,
        args.out,
        resume=args.resume,
        logger=args.logger,
        draw=draw_skill_pictures,
        device=args.device,
    )
    written = f"{args.out}/{MODEL_FILES[config.kind]}"
    if config.kind == "behaviour_prior":
        print(f"wrote {written}: validation NLL {metrics['prior_nll']:.3f} nats per action")
        return 0
    print(
        f"wrote {written}: validation reconstruction MSE {metrics['loss_reconstruction']:.5f}, "
        f"prior NLL {metrics['prior_nll']:.3f}"
    )
    pictures = [
        path for path in (f"{args.out}/reconstruction.png", f"{args.out}/prior_skills.png") if os.path.isfile(path)
    ]
    if pictures:  # drawn for states with a gripper position (not Franka Kitchen's joint-space state)
        print(f"pictures: {', '.join(pictures)}")
    return 0
