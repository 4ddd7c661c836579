"""``reskill collect``: scripted demonstrations (Perlin noise on the controllers) or a Minari
dataset's episodes, into a sharded dataset; the noise options ``reskill controllers`` shares."""

from __future__ import annotations

import argparse
import os


def add_parser(commands: argparse._SubParsersAction) -> None:
    collect = commands.add_parser(
        "collect", help="collect scripted demonstrations (or read a Minari dataset's) into a sharded dataset"
    )
    collect.add_argument(
        "--env",
        help="data-collection env id, e.g. reskill/FetchBlockSkills-v0 (with --from-minari: "
        "default the dataset's, e.g. reskill/FrankaKitchen-v0 for FrankaKitchen-v1)",
    )
    collect.add_argument("--controllers", help="comma-separated: push,pick_place or hook")
    collect.add_argument(
        "--from-minari",
        metavar="ID",
        help="read the episodes of a downloaded Minari dataset instead, "
        "e.g. D4RL/kitchen/mixed-v2 (get it with `minari download ID`)",
    )
    collect.add_argument("--episodes", type=int, default=40_000)
    collect.add_argument("--out", help="dataset folder (with --from-minari default data/ID)")
    collect.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes (default: all cores); with --backend ray, at most this many shards at a "
        "time (default: as many as the cluster runs)",
    )
    collect.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local: processes on this machine; ray: one Ray task per shard, on a local Ray sized to "
        "this machine or the cluster at --address (docs/scaling.md); the same data either way",
    )
    collect.add_argument(
        "--address",
        default=None,
        help="with --backend ray: an existing cluster (host:port of `ray start --head`, ray://host:10001 "
        "or auto; default $RAY_ADDRESS, else a local Ray)",
    )
    collect.add_argument("--seed", type=int, default=0)
    collect.add_argument("--shard-size", type=int, default=200, help="episodes per shard, the unit of --resume")
    collect.add_argument("--skill-horizon", type=int, default=10, help="trajectories longer than this are kept")
    collect.add_argument("--resume", action="store_true", help="finish a dataset a killed run left incomplete")
    collect.add_argument(
        "--pick-place-style",
        choices=("paper", "reference"),
        default="paper",
        help="paper: lift the block at most --max-lift (3 cm) and lower it onto the goal; reference: "
        "carry it 10 cm above the goal and drop it there, as the reference code does",
    )
    collect.add_argument(
        "--max-lift",
        type=float,
        default=None,
        help="pick-and-place lift of the block's centre (m; default 0.03, or 0.10 with --pick-place-style reference)",
    )
    add_noise_args(collect)
    collect.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from reskill_rl.data.collect import CollectConfig, collect

    if args.from_minari:
        return collect_from_minari(args)
    if args.env is None or args.controllers is None or args.out is None:
        raise ValueError("give --env, --controllers and --out (scripted demonstrations) or --from-minari ID")
    controllers = tuple(name.strip() for name in args.controllers.split(",") if name.strip())
    pick_place = pick_place_settings(args)
    if pick_place and "pick_place" not in controllers:
        raise ValueError(
            "--max-lift and --pick-place-style set the pick_place controller, which --controllers does not name"
        )
    config = CollectConfig(
        env_id=args.env,
        controllers=controllers,
        episodes=args.episodes,
        seed=args.seed,
        shard_size=args.shard_size,
        min_length=args.skill_horizon + 1,
        noise=noise_from_args(args),
        controller_settings={"pick_place": pick_place} if pick_place else {},
    )
    workers = args.workers
    if workers is None and args.backend == "local":
        workers = max(1, os.cpu_count() or 1)
    manifest = collect(
        config, args.out, workers=workers, resume=args.resume, backend=args.backend, address=args.address
    )
    counts = manifest["counts"]
    print(f"wrote {args.out}: {counts['kept']} of {counts['attempted']} trajectories kept, {counts['steps']} steps")
    for name, c in counts["controllers"].items():
        print(f"  {name}: {c['attempted']} episodes, {c['successes']} successes, {c['kept']} kept")
    return 0


def collect_from_minari(args: argparse.Namespace) -> int:
    from reskill_rl.data.from_minari import collect_from_minari

    if args.controllers is not None or args.resume:
        raise ValueError("--from-minari reads recorded episodes: drop --controllers and --resume")
    if args.backend != "local" or args.address is not None:
        raise ValueError("--from-minari reads a dataset downloaded here: drop --backend ray and --address")
    out = args.out or os.path.join("data", *args.from_minari.split("/"))
    manifest = collect_from_minari(
        args.from_minari, out, env_id=args.env, min_length=args.skill_horizon + 1, shard_size=args.shard_size
    )
    counts = manifest["counts"]
    print(
        f"wrote {out} for {manifest['config']['env_id']}: {counts['kept']} of {counts['attempted']} episodes of "
        f"{args.from_minari} kept, {counts['steps']} steps"
    )
    return 0


def noise_from_args(args: argparse.Namespace):
    from reskill_rl.controllers.noise import PerlinNoiseConfig

    if args.no_noise:
        return None
    return PerlinNoiseConfig(
        amplitude=args.noise_amplitude,
        time_scale=args.noise_time_scale,
        octaves=args.noise_octaves,
        random_offset=args.noise_random_offset,
    )


def add_noise_args(parser: argparse.ArgumentParser) -> None:
    from reskill_rl.controllers.noise import PerlinNoiseConfig

    default = PerlinNoiseConfig()
    group = parser.add_argument_group("Perlin noise on the position actions (defaults: the reference's)")
    group.add_argument("--noise-amplitude", type=float, default=default.amplitude)
    group.add_argument("--noise-time-scale", type=float, default=default.time_scale, help="noise input per step")
    group.add_argument("--noise-octaves", type=int, default=default.octaves)
    group.add_argument(
        "--noise-random-offset", action="store_true", help="start each trajectory at a random noise point"
    )
    group.add_argument("--no-noise", action="store_true", help="clean controllers")


def pick_place_settings(args: argparse.Namespace) -> dict:
    """``--pick-place-style`` and ``--max-lift`` as the pick-and-place controller's settings."""
    from reskill_rl.controllers import PickPlaceController

    settings = {}
    if args.pick_place_style == "reference":
        settings = dict(PickPlaceController.REFERENCE_SETTINGS)
    if args.max_lift is not None:
        settings["max_lift"] = args.max_lift
    return settings
