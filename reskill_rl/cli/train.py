"""``reskill train``: ReSkill, a baseline (``--algo``) or a recipe file (``--recipe``) on a task, or ``--resume``."""

from __future__ import annotations

import argparse
import os
import sys


def add_parser(commands: argparse._SubParsersAction) -> None:
    from reskill_rl.cli.recipes import ALGOS
    from reskill_rl.envs.registration import task_names

    train = commands.add_parser("train", help="train ReSkill (or a baseline, --algo) on a downstream task")
    train.add_argument(
        "--algo",
        choices=list(ALGOS),
        default=None,
        help="the recipe (recipes/, listed in recipes/README.md; default reskill)",
    )
    train.add_argument(
        "--recipe",
        metavar="PATH",
        default=None,
        help="a recipe file of your own (a module with Config and train, as recipes/*.py) instead of --algo; "
        "give it again with --resume",
    )
    train.add_argument("--task", choices=sorted(task_names()), help="the downstream task")
    train.add_argument("--out", help="run folder (config, checkpoints, metrics.csv, summary.json)")
    train.add_argument(
        "--skills",
        default=None,
        help="a shipped skill model (block, block_ref, hook) or a skills.pt path "
        "(default: the task's, in the task registry: block or hook)",
    )
    train.add_argument(
        "--env-steps", type=int, default=None, help="training budget in env steps (default: the recipe's)"
    )
    train.add_argument("--seed", type=int, default=None)
    train.add_argument(
        "--workers",
        type=int,
        default=None,
        help="collector processes for ReSkill (default: one per core, the fastest; see fastest_workers)",
    )
    train.add_argument(
        "--backend",
        choices=("local", "ray"),
        default=None,
        help="ray: the collectors are remote actors of TorchRL's RayCollector (ReSkill only; docs/scaling.md)",
    )
    train.add_argument("--collectors", type=int, default=None, help="number of collectors (the same as --workers)")
    train.add_argument(
        "--address",
        default=None,
        help="with --backend ray: an existing Ray cluster (host:port, ray://host:10001 or auto; "
        "default $RAY_ADDRESS, else a local Ray)",
    )
    train.add_argument(
        "--config",
        action="append",
        help="yaml overlay of the recipe's Config fields (repeatable), "
        "e.g. recipes/overlays/reference.yaml for the reference code's PPO",
    )
    train.add_argument("--no-residual", action="store_true", help='the "ReSkill, no residual" ablation')
    train.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its last checkpoint")
    train.add_argument(
        "--missing-replay-buffer",
        choices=("refuse", "empty"),
        default="refuse",
        help="with --resume of sac, spirl or hac: what to do when DIR's replay buffer (not in git) is "
        "missing; empty: go on with an empty one, recorded in summary.json (default refuse)",
    )
    train.add_argument("--logger", choices=("csv", "wandb"), default="csv", help="wandb runs offline")
    train.add_argument(
        "--device",
        default="cpu",
        help="where the learner runs (sac): cpu (default), cuda, cuda:N or mps; the simulators stay on the "
        "CPU, and a checkpoint resumes on any device",
    )
    train.add_argument(
        "--time-limit",
        metavar="DURATION",
        type=duration_s,
        default=None,
        help="checkpoint and stop after this long (e.g. 90m, 2h, 45s; a bare number is seconds), "
        f"exit status {STOPPED}; SIGTERM or SIGUSR1 stop the same way. Continue with --resume",
    )
    train.set_defaults(run=run)


STOPPED = 3
"""Exit status of a run stopped on request (``--time-limit``, SIGTERM, SIGUSR1), its checkpoint written."""
UNITS = {"s": 1.0, "m": 60.0, "h": 3600.0}


def duration_s(text: str) -> float:
    """``"90m"``, ``"2h"``, ``"45s"`` or ``"45"`` -> seconds."""
    number, unit = (text[:-1], text[-1]) if text[-1:] in UNITS else (text, "s")
    try:
        seconds = float(number) * UNITS[unit]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a duration: {text!r} (e.g. 90m, 2h, 45s)") from None
    if not seconds >= 0:
        raise argparse.ArgumentTypeError(f"a duration is >= 0, got {text!r}")
    return seconds


def run(args: argparse.Namespace) -> int:
    """Train into ``--out`` (or ``--resume``), holding the folder's lock from the start: a second
    writer is refused before torch and the recipe are even imported (the run folder takes the
    same lock again, shared within this process)."""
    import contextlib

    from reskill_rl.folder_lock import FolderLock

    folder = args.resume or args.out
    with FolderLock(folder, "run folder") if folder else contextlib.nullcontext():
        return _train(args)


def _train(args: argparse.Namespace) -> int:
    import torch

    from reskill_rl.cli import recipes
    from reskill_rl.training.stop import TrainingStopped, stop_requests

    if args.address is not None:
        if args.backend != "ray" and not args.resume:
            raise ValueError("--address names a Ray cluster: give it with --backend ray")
        from reskill_rl.ray_backend import check_address

        check_address(args.address)
        os.environ["RAY_ADDRESS"] = args.address  # read by reskill_rl.ray_backend.connect
    if args.missing_replay_buffer != "refuse" and not args.resume:
        raise ValueError("--missing-replay-buffer is for --resume DIR: a new run starts with an empty buffer anyway")
    module = None
    if args.recipe is not None:
        if args.algo is not None:
            raise ValueError("give --algo or --recipe, not both")
        module = recipes.load_recipe(args.recipe)
    args.algo = args.algo or "reskill"
    if args.resume:
        config, out = recipes.config_from_run(args.resume, args.env_steps, module), args.resume
    else:
        if args.task is None or args.out is None:
            raise ValueError("give --task and --out (or --resume DIR)")
        config, out = config_from_args(args, module), args.out
    torch.set_num_threads(1)  # small MLPs: one thread is faster, and two spin against the env workers
    with stop_requests(args.time_limit):
        try:
            summary = recipes.train(
                config,
                out,
                module=module,
                resume=bool(args.resume),
                logger=args.logger,
                missing_replay_buffer=args.missing_replay_buffer,
                device=args.device,
            )
        except TrainingStopped as stopped:
            print(f"reskill train: {config.task} {stopped}", file=sys.stderr)
            return STOPPED
    print(
        f"{config.task}: success {summary['final_success_rate']:.2f} (best {summary['best_success_rate']:.2f}) "
        f"after {summary['env_steps']} env steps in {summary['wall_time_s'] / 60:.1f} min"
    )
    print(f"run folder: {out} (metrics.csv, summary.json, checkpoint/)")
    if os.path.isfile(os.path.join(out, "metrics.csv")):  # a recipe file of one's own may write none
        from reskill_rl.analysis.seed_bands import plot_against_seeds

        curve = plot_against_seeds(
            out,
            os.path.join(out, "learning_curve.png"),
            config.to_dict(),
            config.method,
            config.method,
            title=f"{config.task}, seed {config.seed}",
        )
        print(f"learning curve, over the committed seeds of its setting: {curve}")
    return 0


def config_from_args(args: argparse.Namespace, module=None):
    """The config of `reskill train --algo ALGO --task TASK`, or of the recipe ``module`` (``--recipe``)."""
    from reskill_rl.cli import recipes

    overrides = {}
    if getattr(args, "collectors", None) is not None:
        if args.workers is not None and args.workers != args.collectors:
            raise ValueError("--collectors and --workers both set the number of collectors; give one")
        args.workers = args.collectors
    if getattr(args, "backend", None) == "ray":
        if module is not None or recipes.ALGOS[args.algo][0] != "reskill":
            ray_algos = ", ".join(name for name, (file, _) in recipes.ALGOS.items() if file == "reskill")
            raise ValueError(
                f"--backend ray collects for the ReSkill recipes only ({ray_algos}); {args.algo} "
                "collects in the training process"
            )
        overrides["backend"] = "ray"
    for name in ("env_steps", "seed", "skills", "workers"):
        value = getattr(args, name, None)
        if value is not None:
            overrides[name] = value
    if getattr(args, "no_residual", False):
        overrides["residual"] = False
    overlays = tuple(args.config or ())
    config = recipes.config_for(args.algo, args.task, overlays=overlays, module=module, **overrides)
    from reskill_rl.training.config import read_yaml

    set_elsewhere = "workers" in overrides or any("workers" in read_yaml(path) for path in overlays)
    if hasattr(config, "workers") and not set_elsewhere:
        workers = fastest_workers(config)
        if workers != config.workers:
            config = recipes.config_for(
                args.algo, args.task, overlays=overlays, module=module, **overrides, workers=workers
            )
    return config


def fastest_workers(config, cores: int | None = None) -> int:
    """The collector processes ``reskill train`` uses when ``--workers`` is not given: one per core
    (``cores``, default all of this machine's), or the most below that which divide the config's
    ``skills_per_batch`` into whole ``num_envs`` rows (``ReSkillConfig`` requires it)."""
    cores = max(1, os.cpu_count() or 1) if cores is None else cores
    return next(w for w in range(cores, 0, -1) if config.skills_per_batch % (config.num_envs * w) == 0)
