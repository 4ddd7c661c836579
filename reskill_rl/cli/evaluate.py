"""``reskill evaluate``: a trained run's success on seeded episodes (any ``--algo``); for ReSkill runs
also how they ended and a video."""

from __future__ import annotations

import argparse
from pathlib import Path

RESKILL_ALGOS = ("reskill", "reskill_no_residual", "reskill_no_prior")
"""The algorithms whose runs ``--outcomes`` and ``--video`` read (their skill env's episodes)."""


def add_parser(commands: argparse._SubParsersAction) -> None:
    evaluate = commands.add_parser(
        "evaluate", help="success rate of a trained run (any --algo), and a video of a ReSkill run"
    )
    evaluate.add_argument("run_dir", metavar="RUN", help="a run folder of reskill train")
    evaluate.add_argument("--episodes", type=int, default=50)
    evaluate.add_argument("--seed", type=int, default=2_000_003, help="first episode's seed (apart from training's)")
    evaluate.add_argument(
        "--sample",
        action="store_true",
        help="the exploring policy, sampling its actions as in training (seeded by --seed), instead of "
        "the deterministic one (each distribution's mode) that training's evaluations run",
    )
    evaluate.add_argument("--video", default=None, help="write one deterministic episode as a GIF here (ReSkill runs)")
    evaluate.add_argument(
        "--outcomes",
        action="store_true",
        help="also say how each episode ended (the task's words: e.g. Pyramid Stack's 'held in the air'; ReSkill runs)",
    )
    evaluate.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import torch
    from torchrl.envs.utils import ExplorationType

    from reskill_rl.recipes import algo_of, config_from_run, recipe
    from reskill_rl.training.runs import CHECKPOINT, CONFIG, read_checkpoint

    torch.set_num_threads(1)
    torch.manual_seed(args.seed)  # a sampled evaluation draws the same noise for the same --seed
    exploration = ExplorationType.RANDOM if args.sample else ExplorationType.DETERMINISTIC
    policy_words = "sampled" if args.sample else "deterministic"
    # no config.json: the ReSkill path, whose loader names the missing checkpoint and how to make one
    config = config_from_run(args.run_dir) if (Path(args.run_dir) / CONFIG).is_file() else None
    algo = "reskill" if config is None else algo_of(config.to_dict())
    if algo in RESKILL_ALGOS:
        return _evaluate_reskill(args, exploration, policy_words)
    if args.video or args.outcomes:
        raise ValueError(f"--video and --outcomes read ReSkill runs; {args.run_dir} is a {algo} run")
    payload = read_checkpoint(Path(args.run_dir) / CHECKPOINT, algo)
    result = recipe(algo).evaluator(config, payload["agent"])(args.episodes, args.seed, exploration)
    print(
        f"{config.task}, {algo} at {payload['progress']['env_steps']} env steps, {policy_words} policy: "
        f"success {result['success_rate']:.2f}, return {result['episode_return']:.1f} over {args.episodes} episodes"
    )
    return 0


def _evaluate_reskill(args: argparse.Namespace, exploration, policy_words: str) -> int:
    from reskill_rl.analysis.video import write_gif
    from reskill_rl.training.reskill import evaluate, load_agent, make_skill_env, record_episode
    from reskill_rl.training.runs import eval_batch_size

    agent, skill_model, config, progress = load_agent(args.run_dir)
    env = make_skill_env(
        config, skill_model, agent.residual, args.seed, num_envs=eval_batch_size(args.episodes, config.num_envs)
    )
    try:
        if args.outcomes:  # one pass: the outcomes' episodes are evaluate's, and give its numbers
            from reskill_rl.analysis.outcomes import episode_outcomes, outcome_table

            ends = episode_outcomes(env, agent.policy, args.episodes, args.seed, exploration)
            result = ends.summary()
        else:
            result = evaluate(env, agent.policy, args.episodes, args.seed, exploration)
    finally:
        env.close()
    print(
        f"{config.task} at {progress['env_steps']} env steps (residual weight {agent.residual.gate.weight():.2f}), "
        f"{policy_words} policy: success {result['success_rate']:.2f}, return {result['episode_return']:.1f} "
        f"over {args.episodes} episodes"
    )
    if args.outcomes:
        print(f"how the episodes ended:\n{outcome_table(ends.outcomes)}")
    if args.video:
        frames, success = record_episode(agent, skill_model, config, args.seed)
        print(f"video of one episode ({'solved' if success else 'not solved'}): {write_gif(frames, args.video)}")
    return 0
