"""The ``reskill`` command. Each subcommand parses its arguments and calls library code."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence

QUICKSTART_ENV_STEPS = 500_000
"""The quickstart's budget: about 9 minutes on 2 cores (300k steps took 5.2 min, docs/agent.md)."""


def _envs(args: argparse.Namespace) -> int:
    from reskill_rl.envs.params import HORIZON
    from reskill_rl.envs.registration import TASKS, env_class

    rows = [("id", "state", "obs+goal", "horizon", "what changes from the data-collection scene", "overrides")]
    for env_id, (_, horizon) in TASKS.items():
        task = env_class(env_id)
        layout = task.layout
        overrides = ", ".join(["horizon", *task.params])
        rows.append((env_id, str(layout.state_dim), f"{layout.obs_dim}+{layout.goal_dim}", str(horizon), task.summary, overrides))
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


def _pick_place_settings(args: argparse.Namespace) -> dict:
    """``--pick-place-style`` and ``--max-lift`` as the pick-and-place controller's settings."""
    from reskill_rl.controllers import PickPlaceController

    settings = {}
    if args.pick_place_style == "reference":
        settings = dict(PickPlaceController.REFERENCE_SETTINGS)
    if args.max_lift is not None:
        settings["max_lift"] = args.max_lift
    return settings


def _collect(args: argparse.Namespace) -> int:
    from reskill_rl.data.collect import CollectConfig, collect

    if args.from_minari:
        return _collect_from_minari(args)
    if args.env is None or args.controllers is None or args.out is None:
        raise ValueError("give --env, --controllers and --out (scripted demonstrations) or --from-minari ID")
    controllers = tuple(name.strip() for name in args.controllers.split(",") if name.strip())
    pick_place = _pick_place_settings(args)
    if pick_place and "pick_place" not in controllers:
        raise ValueError("--max-lift and --pick-place-style set the pick_place controller, which --controllers does not name")
    config = CollectConfig(
        env_id=args.env,
        controllers=controllers,
        episodes=args.episodes,
        seed=args.seed,
        shard_size=args.shard_size,
        min_length=args.skill_horizon + 1,
        noise=_noise_from_args(args),
        controller_settings={"pick_place": pick_place} if pick_place else {},
    )
    workers = args.workers
    if workers is None and args.backend == "local":
        workers = max(1, os.cpu_count() or 1)
    manifest = collect(config, args.out, workers=workers, resume=args.resume, backend=args.backend, address=args.address)
    counts = manifest["counts"]
    print(f"wrote {args.out}: {counts['kept']} of {counts['attempted']} trajectories kept, {counts['steps']} steps")
    for name, c in counts["controllers"].items():
        print(f"  {name}: {c['attempted']} episodes, {c['successes']} successes, {c['kept']} kept")
    return 0


def _collect_from_minari(args: argparse.Namespace) -> int:
    from reskill_rl.data.from_minari import collect_from_minari

    if args.controllers is not None or args.resume:
        raise ValueError("--from-minari reads recorded episodes: drop --controllers and --resume")
    if args.backend != "local" or args.address is not None:
        raise ValueError("--from-minari reads a dataset downloaded here: drop --backend ray and --address")
    out = args.out or os.path.join("data", *args.from_minari.split("/"))
    manifest = collect_from_minari(args.from_minari, out, env_id=args.env, min_length=args.skill_horizon + 1,
                                   shard_size=args.shard_size)
    counts = manifest["counts"]
    print(f"wrote {out} for {manifest['config']['env_id']}: {counts['kept']} of {counts['attempted']} episodes of "
          f"{args.from_minari} kept, {counts['steps']} steps")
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

    from reskill_rl.training.skills import MODEL_FILES, SkillTrainingConfig, train_skills

    values = {}
    if args.config:
        try:
            values = yaml.safe_load(open(args.config)) or {}
        except (OSError, yaml.YAMLError) as error:
            raise ValueError(f"cannot read the config {args.config}: {error}") from error
    if args.steps is not None:
        values["steps"] = args.steps
    if args.kind is not None:
        values["kind"] = args.kind.replace("-", "_")
    config = SkillTrainingConfig.from_dict(values, source=args.config or "defaults")
    metrics = train_skills(config, args.data, args.out, resume=args.resume, logger=args.logger)
    written = f"{args.out}/{MODEL_FILES[config.kind]}"
    if config.kind == "behaviour_prior":
        print(f"wrote {written}: validation NLL {metrics['prior_nll']:.3f} nats per action")
        return 0
    print(f"wrote {written}: validation reconstruction MSE {metrics['loss_reconstruction']:.5f}, prior NLL {metrics['prior_nll']:.3f}")
    pictures = [path for path in (f"{args.out}/reconstruction.png", f"{args.out}/prior_skills.png") if os.path.isfile(path)]
    if pictures:  # drawn for states with a gripper position (not Franka Kitchen's joint-space state)
        print(f"pictures: {', '.join(pictures)}")
    return 0


def _reskill_config(args: argparse.Namespace):
    """The config of `reskill train --algo ALGO --task TASK` (any recipe, despite the name)."""
    from reskill_rl import recipes

    overrides = {}
    if getattr(args, "collectors", None) is not None:
        if args.workers is not None and args.workers != args.collectors:
            raise ValueError("--collectors and --workers both set the number of collectors; give one")
        args.workers = args.collectors
    if getattr(args, "backend", None) == "ray":
        if recipes.ALGOS[args.algo][0] != "reskill":
            ray_algos = ", ".join(name for name, (module, _) in recipes.ALGOS.items() if module == "reskill")
            raise ValueError(f"--backend ray collects for the ReSkill recipes only ({ray_algos}); {args.algo} "
                             "collects in the training process")
        overrides["backend"] = "ray"
    for name in ("env_steps", "seed", "skills", "workers"):
        value = getattr(args, name, None)
        if value is not None:
            overrides[name] = value
    if getattr(args, "no_residual", False):
        overrides["residual"] = False
    overlays = tuple(args.config or ())
    config = recipes.config_for(args.algo, args.task, overlays=overlays, **overrides)
    from reskill_rl.training.reskill_config import read_yaml

    set_elsewhere = "workers" in overrides or any("workers" in read_yaml(path) for path in overlays)
    if hasattr(config, "workers") and not set_elsewhere:
        workers = fastest_workers(config)
        if workers != config.workers:
            config = recipes.config_for(args.algo, args.task, overlays=overlays, **overrides, workers=workers)
    return config


def fastest_workers(config, cores: int | None = None) -> int:
    """The collector processes ``reskill train`` uses when ``--workers`` is not given: one per core
    (``cores``, default all of this machine's), or the most below that which divide the config's
    ``skills_per_batch`` into whole ``num_envs`` rows (``ReSkillConfig`` requires it)."""
    cores = max(1, os.cpu_count() or 1) if cores is None else cores
    return next(w for w in range(cores, 0, -1) if config.skills_per_batch % (config.num_envs * w) == 0)


def _train(args: argparse.Namespace) -> int:
    import torch

    from reskill_rl import recipes

    if args.address is not None:
        if args.backend != "ray" and not args.resume:
            raise ValueError("--address names a Ray cluster: give it with --backend ray")
        from reskill_rl.ray_backend import check_address

        check_address(args.address)
        os.environ["RAY_ADDRESS"] = args.address  # read by reskill_rl.ray_backend.connect
    if args.resume:
        config, out = recipes.config_from_run(args.resume, args.env_steps), args.resume
    else:
        if args.task is None or args.out is None:
            raise ValueError("give --task and --out (or --resume DIR)")
        config, out = _reskill_config(args), args.out
    torch.set_num_threads(1)  # small MLPs: one thread is faster, and two spin against the env workers
    summary = recipes.train(config, out, resume=bool(args.resume), logger=args.logger)
    print(f"{config.task}: success {summary['final_success_rate']:.2f} (best {summary['best_success_rate']:.2f}) "
          f"after {summary['env_steps']} env steps in {summary['wall_time_s'] / 60:.1f} min")
    print(f"run folder: {out} (metrics.csv, summary.json, checkpoint.pt)")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    import torch

    from reskill_rl.analysis.video import write_gif
    from reskill_rl.training.reskill import evaluate, load_agent, make_skill_env, record_episode
    from reskill_rl.training.runs import eval_batch_size

    torch.set_num_threads(1)
    agent, skill_model, config, progress = load_agent(args.run_dir)
    env = make_skill_env(config, skill_model, agent.residual, args.seed, num_envs=eval_batch_size(args.episodes, config.num_envs))
    try:
        if args.outcomes:  # one pass: the outcomes' episodes are evaluate's, and give its numbers
            from reskill_rl.analysis.outcomes import episode_outcomes, outcome_table

            ends = episode_outcomes(env, agent.policy, args.episodes, args.seed)
            result = ends.summary()
        else:
            result = evaluate(env, agent.policy, args.episodes, args.seed)
    finally:
        env.close()
    print(f"{config.task} at {progress['env_steps']} env steps (residual weight {agent.residual.gate.weight():.2f}): "
          f"success {result['success_rate']:.2f}, return {result['episode_return']:.1f} over {args.episodes} episodes")
    if args.outcomes:
        print(f"how the episodes ended:\n{outcome_table(ends.outcomes)}")
    if args.video:
        frames, success = record_episode(agent, skill_model, config, args.seed)
        print(f"video of one episode ({'solved' if success else 'not solved'}): {write_gif(frames, args.video)}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from reskill_rl.analysis.compare import compare

    figure, table = compare(args.run_dirs, args.out)
    print(table)
    print(f"\nfigure: {figure}, table: {figure.with_suffix('.md')}")
    return 0


def _quickstart(args: argparse.Namespace) -> int:
    import time

    import torch

    from reskill_rl.analysis.learning_curves import plot_learning_curves
    from reskill_rl.analysis.video import write_gif
    from reskill_rl.training.reskill import load_agent, record_episode, train_reskill
    from reskill_rl.training.reskill_config import ReSkillConfig

    torch.set_num_threads(1)
    out = args.out or os.path.join("runs", "quickstart", time.strftime("%Y%m%d-%H%M%S"))
    settings = dict(env_steps=args.env_steps, seed=args.seed, eval_every=max(1, args.env_steps // 15),
                    checkpoint_every=args.env_steps)
    workers = args.workers or fastest_workers(ReSkillConfig.for_task("slippery_push", **settings))
    config = ReSkillConfig.for_task("slippery_push", **settings, workers=workers)
    print(f"ReSkill on Slippery Push from the shipped block skills: {config.env_steps} env steps into {out}")
    summary = train_reskill(config, out)
    curve = plot_learning_curves({"ReSkill": [out]}, os.path.join(out, "learning_curve.png"),
                                 title=f"Slippery Push, seed {config.seed}")
    agent, skill_model, config, _ = load_agent(out)
    frames, success = record_episode(agent, skill_model, config, seed=args.seed + 7)
    video = write_gif(frames, os.path.join(out, "final_policy.gif"))
    print(f"success {summary['final_success_rate']:.2f} (best {summary['best_success_rate']:.2f}) "
          f"in {summary['wall_time_s'] / 60:.1f} min")
    print(f"learning curve: {curve}")
    print(f"final policy ({'solved' if success else 'not solved'}): {video}")
    return 0


def _explore(args: argparse.Namespace) -> int:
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


def _bench(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from reskill_rl.bench import format_table, run_bench

    if args.json and not Path(args.json).resolve().parent.is_dir():
        raise FileNotFoundError(f"no folder for --json {args.json}")
    stages = [name.strip() for name in args.stages.split(",") if name.strip()] if args.stages else None
    result = run_bench(quick=args.quick, budget_scale=args.budget_scale, min_rounds=args.min_rounds, stages=stages)
    print(format_table(result))
    text = json.dumps(result, indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
        print(f"wrote {args.json}")
    else:
        print(text)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``reskill`` command's parser: one subcommand per job, each with its ``run`` function."""
    parser = argparse.ArgumentParser(prog="reskill", description="Residual Skill Policies on TorchRL and MuJoCo.")
    commands = parser.add_subparsers(dest="command", required=True)
    envs = commands.add_parser("envs", help="list the registered tasks: state size, horizon, what changes")
    envs.add_argument("-v", "--verbose", action="store_true", help="also list each task's overrides")
    envs.set_defaults(run=_envs)

    workers_default = max(1, os.cpu_count() or 1)
    collect = commands.add_parser("collect", help="collect scripted demonstrations (or read a Minari dataset's) into a sharded dataset")
    collect.add_argument("--env", help="data-collection env id, e.g. reskill/FetchBlockSkills-v0 (with --from-minari: "
                                       "default the dataset's, e.g. reskill/FrankaKitchen-v0 for FrankaKitchen-v1)")
    collect.add_argument("--controllers", help="comma-separated: push,pick_place or hook")
    collect.add_argument("--from-minari", metavar="ID", help="read the episodes of a downloaded Minari dataset instead, "
                         "e.g. D4RL/kitchen/mixed-v2 (get it with `minari download ID`)")
    collect.add_argument("--episodes", type=int, default=40_000)
    collect.add_argument("--out", help="dataset folder (with --from-minari default data/ID)")
    collect.add_argument("--workers", type=int, default=None,
                         help="worker processes (default: all cores); with --backend ray, at most this many shards at a "
                              "time (default: as many as the cluster runs)")
    collect.add_argument("--backend", choices=("local", "ray"), default="local",
                         help="local: processes on this machine; ray: one Ray task per shard, on a local Ray sized to "
                              "this machine or the cluster at --address (docs/scaling.md); the same data either way")
    collect.add_argument("--address", default=None,
                         help="with --backend ray: an existing cluster (host:port of `ray start --head`, ray://host:10001 "
                              "or auto; default $RAY_ADDRESS, else a local Ray)")
    collect.add_argument("--seed", type=int, default=0)
    collect.add_argument("--shard-size", type=int, default=200, help="episodes per shard, the unit of --resume")
    collect.add_argument("--skill-horizon", type=int, default=10, help="trajectories longer than this are kept")
    collect.add_argument("--resume", action="store_true", help="finish a dataset a killed run left incomplete")
    collect.add_argument("--pick-place-style", choices=("paper", "reference"), default="paper",
                         help="paper: lift the block at most --max-lift (3 cm) and lower it onto the goal; reference: "
                              "carry it 10 cm above the goal and drop it there, as the reference code does")
    collect.add_argument("--max-lift", type=float, default=None,
                         help="pick-and-place lift of the block's centre (m; default 0.03, or 0.10 with --pick-place-style reference)")
    _add_noise_args(collect)
    collect.set_defaults(run=_collect)

    report = commands.add_parser("controllers", help="success of each controller, clean and noisy, on every task")
    report.add_argument("--episodes", type=int, default=50, help="seeded episodes per table cell")
    report.add_argument("--seed", type=int, default=0)
    report.add_argument("--workers", type=int, default=workers_default)
    _add_noise_args(report)
    report.set_defaults(run=_controllers)

    skills = commands.add_parser("train-skills", help="train the skill VAE and its real NVP prior (or --kind behaviour-prior: the single-step behaviour prior) on a dataset")
    skills.add_argument("--data", required=True, help="a dataset folder made by reskill collect")
    skills.add_argument("--out", required=True, help="run folder (checkpoints, logs, pictures)")
    skills.add_argument("--steps", type=int, default=None, help="optimiser steps (overrides the config)")
    skills.add_argument("--config", default=None, help="yaml of SkillTrainingConfig fields, e.g. recipes/skills_block.yaml")
    skills.add_argument("--kind", choices=("skills", "behaviour-prior"), default=None,
                        help="skills: the skill VAE and its prior (default); behaviour-prior: the single-step real NVP "
                             "over actions (PARROT), the exploration study's baseline (overrides the config)")
    skills.add_argument("--resume", action="store_true", help="continue a run from its last checkpoint")
    skills.add_argument("--logger", choices=("csv", "wandb"), default="csv", help="wandb runs offline")
    skills.set_defaults(run=_train_skills)

    from reskill_rl.training.reskill_config import TASK_IDS

    from reskill_rl.recipes import ALGOS

    train = commands.add_parser("train", help="train ReSkill (or a baseline, --algo) on a downstream task")
    train.add_argument("--algo", choices=list(ALGOS), default="reskill",
                       help="the recipe (reskill_rl/recipes/, listed in recipes/README.md; default reskill)")
    train.add_argument("--task", choices=sorted(TASK_IDS), help="the downstream task")
    train.add_argument("--out", help="run folder (config, checkpoints, metrics.csv, summary.json)")
    train.add_argument("--skills", default=None, help="a shipped skill model (block, block_ref, hook) or a skills.pt path (default: the task family's shipped model: block or hook)")
    train.add_argument("--env-steps", type=int, default=None, help="training budget in env steps (default: the recipe's)")
    train.add_argument("--seed", type=int, default=None)
    train.add_argument("--workers", type=int, default=None,
                       help="collector processes for ReSkill (default: one per core, the fastest; see fastest_workers)")
    train.add_argument("--backend", choices=("local", "ray"), default=None,
                       help="ray: the collectors are remote actors of TorchRL's RayCollector (ReSkill only; docs/scaling.md)")
    train.add_argument("--collectors", type=int, default=None, help="number of collectors (the same as --workers)")
    train.add_argument("--address", default=None,
                       help="with --backend ray: an existing Ray cluster (host:port, ray://host:10001 or auto; "
                            "default $RAY_ADDRESS, else a local Ray)")
    train.add_argument("--config", action="append", help="yaml overlay of ReSkillConfig fields (repeatable), "
                       "e.g. reskill_rl/recipes/reference.yaml for the reference code's PPO")
    train.add_argument("--no-residual", action="store_true", help='the "ReSkill, no residual" ablation')
    train.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its last checkpoint")
    train.add_argument("--logger", choices=("csv", "wandb"), default="csv", help="wandb runs offline")
    train.set_defaults(run=_train)

    evaluate = commands.add_parser("evaluate", help="success rate of a trained ReSkill run, and a video")
    evaluate.add_argument("run_dir", metavar="RUN", help="a run folder of reskill train")
    evaluate.add_argument("--episodes", type=int, default=50)
    evaluate.add_argument("--seed", type=int, default=2_000_003, help="first episode's seed (apart from training's)")
    evaluate.add_argument("--video", default=None, help="write one episode as a GIF here")
    evaluate.add_argument("--outcomes", action="store_true",
                          help="also say how each episode ended (the task's words: e.g. Pyramid Stack's 'held in the air')")
    evaluate.set_defaults(run=_evaluate)

    compare = commands.add_parser("compare", help="success against env steps per method, one panel per task (Figure 5), and a table")
    compare.add_argument("run_dirs", nargs="+", metavar="RUN_DIR",
                         help="run folders of reskill train (any --algo), or folders holding them; a method's seeds are averaged")
    compare.add_argument("--out", required=True, help="the figure (PNG); the markdown table goes beside it (.md)")
    compare.set_defaults(run=_compare)

    quick = commands.add_parser("quickstart", help="the main job: ReSkill on Slippery Push, curve and video (~15 min)")
    quick.add_argument("--env-steps", type=int, default=QUICKSTART_ENV_STEPS)
    quick.add_argument("--seed", type=int, default=0)
    quick.add_argument("--out", default=None, help="run folder (default runs/quickstart/<time>)")
    quick.add_argument("--workers", type=int, default=None, help="collector processes (default: one per core)")
    quick.set_defaults(run=_quickstart)

    explore = commands.add_parser("explore", help="share of exploration steps that manipulate the object, per strategy (Table 1, Figure 7)")
    explore.add_argument("--env", default="reskill/FetchBlockSkills-v0", help="a reskill env id (default: the block collection env)")
    explore.add_argument("--steps", type=int, default=20_000, help="env steps per strategy (the paper's 20k)")
    explore.add_argument("--strategies", default="skill_prior,skill_space,behaviour_prior,gaussian",
                         help="comma-separated subset of skill_prior,skill_space,behaviour_prior,gaussian")
    explore.add_argument("--out", required=True, help="folder for exploration.csv, exploration.md and exploration.png")
    explore.add_argument("--seed", type=int, default=0, help="episode i starts from reset(seed + i) for every strategy")
    explore.add_argument("--skills", default=None, help="skill model: a shipped name or a skills.pt (default: the env family's)")
    explore.add_argument("--behaviour-prior", default=None, help="a shipped behaviour prior (behaviour_block) or a behaviour_prior.pt")
    explore.add_argument("--interaction", choices=("any", "contact", "moved"), default="any",
                         help="what counts: contact (gripper touches an object), moved (an object moves > --move-threshold "
                              "in the step) or any (either; default)")
    explore.add_argument("--objects", default="object0", help="comma-separated body names of the relevant objects")
    explore.add_argument("--move-threshold", type=float, default=1e-3, help="displacement in one step that counts as moving (m)")
    explore.add_argument("--figure-starts", type=int, default=3, help="start states in the trajectory figure")
    explore.add_argument("--figure-rollouts", type=int, default=6, help="episodes per start state in the figure")
    explore.set_defaults(run=_explore)

    bench = commands.add_parser("bench", help="speed of every stage against the simulator's own, measured in one sitting")
    bench.add_argument("--quick", action="store_true", help="about a minute (CI, checking a change); the full run takes 5-10")
    bench.add_argument("--json", default=None, help="write the results here (default: print them after the table)")
    bench.add_argument("--stages", default=None, help="comma-separated subset of env_raw,env_torchrl,skill_env,collect,train,train_async,skills_fit")
    bench.add_argument("--budget-scale", type=float, default=1.0, help="multiply every stage's measuring time (0: the minimum rounds only)")
    bench.add_argument("--min-rounds", type=int, default=3, help="at least this many subject/baseline rounds per stage")
    bench.set_defaults(run=_bench)
    return parser


TRACEBACK_ENV = "RESKILL_TRACEBACK"
"""Set this environment variable to 1 to see the traceback of an error instead of its one line."""


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command. An error ends in one line on stderr, ``reskill CMD: error: ...``, and exit
    status 2 for bad input (a value, a file, a folder, a checkpoint) or 1 for a failure while
    running (a full disk, a dead worker, anything unforeseen); Ctrl-C exits with 130."""
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except KeyboardInterrupt:
        print(f"reskill {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as error:
        if os.environ.get(TRACEBACK_ENV) == "1":
            raise
        from reskill_rl.modules import SkillCheckpointError

        bad_input = isinstance(error, (ValueError, TypeError, FileExistsError, FileNotFoundError, NotADirectoryError,
                                       SkillCheckpointError))
        text = " ".join(str(error).split()) or "(no message)"
        if not bad_input:
            text = f"{type(error).__name__}: {text} ({TRACEBACK_ENV}=1 shows the traceback)"
        print(f"reskill {args.command}: error: {text}", file=sys.stderr)
        return 2 if bad_input else 1


if __name__ == "__main__":
    sys.exit(main())
