"""``reskill evaluate``: a trained run's success on seeded episodes (any ``--algo``); for ReSkill runs
also how they ended and a video. ``--final`` runs a finished run's final evaluation (the one
training ends with) and writes it into its ``summary.json``, for runs that ended without one.
``--policy`` evaluates a program of ``reskill export`` instead of a run folder, on the same seeds."""

from __future__ import annotations

import argparse
from pathlib import Path

SEED = 2_000_003
"""``--seed``'s default: apart from training's and the evaluations' seeds."""


def add_parser(commands: argparse._SubParsersAction) -> None:
    evaluate = commands.add_parser(
        "evaluate", help="success rate of a trained run (any --algo), and a video of a ReSkill run"
    )
    evaluate.add_argument("run_dir", metavar="RUN", nargs="?", help="a run folder of reskill train")
    evaluate.add_argument(
        "--policy",
        default=None,
        help="instead of RUN, a program of reskill export, run through reskill_rl.deploy on the episodes "
        "RUN's evaluation runs with the same --seed and --episodes",
    )
    evaluate.add_argument(
        "--task",
        default=None,
        help="with --policy: the task to run it on (default its own, with its run's env settings; another task "
        "of the same state size runs with that task's defaults)",
    )
    evaluate.add_argument("--episodes", type=int, default=None, help="episodes (default 50; 100 with --final)")
    evaluate.add_argument(
        "--seed", type=int, default=None, help=f"first episode's seed (apart from training's; default {SEED})"
    )
    evaluate.add_argument(
        "--final",
        action="store_true",
        help="the run's final evaluation (deterministic, on its own seeds, as training ends with), "
        "written into its summary.json as final_eval; the run must be finished (summary.json and checkpoint/)",
    )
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
    _check_source(args)
    if args.policy is not None:
        return _evaluate_program(args)
    import torch
    from torchrl.envs.utils import ExplorationType

    from reskill_rl.cli.recipes import config_from_run, recipe
    from reskill_rl.training.checkpoints import read_checkpoint
    from reskill_rl.training.runs import CONFIG

    torch.set_num_threads(1)
    if args.final:
        return _final_evaluation(args)
    args.episodes = 50 if args.episodes is None else args.episodes
    args.seed = SEED if args.seed is None else args.seed
    torch.manual_seed(args.seed)  # a sampled evaluation draws the same noise for the same --seed
    exploration = ExplorationType.RANDOM if args.sample else ExplorationType.DETERMINISTIC
    policy_words = "sampled" if args.sample else "deterministic"
    # no config.json: the ReSkill path, whose loader names the missing checkpoint and how to make one
    config = config_from_run(args.run_dir) if (Path(args.run_dir) / CONFIG).is_file() else None
    if config is None or config.algo == "reskill":  # the ablations included
        return _evaluate_reskill(args, exploration, policy_words)
    algo = config.algo
    if args.video or args.outcomes:
        raise ValueError(f"--video and --outcomes read ReSkill runs; {args.run_dir} is a {algo} run")
    payload = read_checkpoint(args.run_dir, algo)
    result = recipe(algo).evaluator(config, payload["agent"])(args.episodes, args.seed, exploration)
    print(
        f"{config.task}, {algo} at {payload['progress']['env_steps']} env steps, {policy_words} policy: "
        f"success {result['success_rate']:.2f}, return {result['episode_return']:.1f} over {args.episodes} episodes"
    )
    return 0


def _evaluate_reskill(args: argparse.Namespace, exploration, policy_words: str) -> int:
    from reskill_rl.analysis.video import write_gif
    from reskill_rl.training.evaluation import eval_batch_size
    from reskill_rl.training.reskill import evaluate, load_agent, make_skill_env, record_episode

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


def _check_source(args: argparse.Namespace) -> None:
    """``ValueError`` unless exactly one of RUN and ``--policy`` names what to evaluate, and
    ``--task`` comes with ``--policy``."""
    if (args.run_dir is None) == (args.policy is None):
        raise ValueError("name one thing to evaluate: a run folder RUN or an exported program --policy FILE")
    if args.task is not None and args.policy is None:
        raise ValueError("--task goes with --policy: a run folder's task is its own")


def _evaluate_program(args: argparse.Namespace) -> int:
    """``--policy``: the exported program on a task's gymnasium env (its run's env settings when the
    task is its own), through :func:`reskill_rl.deploy.evaluate`: episode ``i`` seeded ``--seed + i``
    as in a run folder's evaluation, so a deterministic program's success is the run's. ``--sample``
    (a ``--stochastic`` program) draws its noise from a generator seeded ``--seed``."""
    import torch

    from reskill_rl.deploy import evaluate, load_policy
    from reskill_rl.training.export import task_env

    if args.final or args.video or args.outcomes:
        raise ValueError("--final, --video and --outcomes read run folders: drop them with --policy")
    torch.set_num_threads(1)
    episodes = 50 if args.episodes is None else args.episodes
    seed = SEED if args.seed is None else args.seed
    policy = load_policy(args.policy)
    task = policy.task if args.task is None else args.task
    env = task_env(task, policy.metadata["env"] if task == policy.task else {})
    generator = torch.Generator().manual_seed(seed)
    try:
        result = evaluate(policy, env, episodes, seed, sample=args.sample, generator=generator)
    finally:
        env.close()
    words = "sampled" if args.sample else "deterministic"
    print(
        f"{task}, the exported {policy.metadata['method']} policy of {policy.task} at {policy.metadata['env_steps']} "
        f"env steps ({args.policy}), {words} policy: success {result['success_rate']:.2f}, return "
        f"{result['episode_return']:.1f} over {episodes} episodes"
    )
    return 0


def _final_evaluation(args: argparse.Namespace) -> int:
    """``--final``: :func:`~reskill_rl.training.evaluation.final_evaluation` of a finished run's checkpoint,
    written atomically into its ``summary.json`` as ``final_eval`` (the other keys as they were),
    holding the run folder's lock so that no training writes it meanwhile."""
    import json

    from reskill_rl.cli.recipes import config_from_run, recipe
    from reskill_rl.files import write_json_atomic
    from reskill_rl.folder_lock import FolderLock
    from reskill_rl.training.checkpoints import CHECKPOINT, has_checkpoint, read_checkpoint
    from reskill_rl.training.evaluation import FINAL_EVAL, final_evaluation
    from reskill_rl.training.runs import SUMMARY

    if args.seed is not None or args.sample or args.video or args.outcomes:
        raise ValueError(
            "--final runs the deterministic policy on its own seeds: drop --seed, --sample, --video, --outcomes"
        )
    episodes = 100 if args.episodes is None else args.episodes
    run_dir = Path(args.run_dir)
    missing = [SUMMARY] * (not (run_dir / SUMMARY).is_file()) + [f"{CHECKPOINT}/"] * (not has_checkpoint(run_dir))
    if missing:
        raise FileNotFoundError(
            f"{run_dir} is not a finished run (no {' or '.join(missing)}): --final evaluates a finished run; "
            f"finish it with `reskill train --resume {run_dir}`"
        )
    with FolderLock(run_dir, "run folder"):
        config = config_from_run(run_dir)
        payload = read_checkpoint(run_dir, config.algo)
        summary = json.loads((run_dir / SUMMARY).read_text())
        steps = payload["progress"]["env_steps"]
        if summary.get("env_steps") != steps:
            raise ValueError(
                f"{run_dir}'s checkpoint is at {steps} env steps, its summary.json at {summary.get('env_steps')}: "
                f"the run is unfinished; finish it with `reskill train --resume {run_dir}`"
            )
        result = final_evaluation(recipe(config.algo).evaluator, config, payload["agent"], steps, episodes)
        write_json_atomic(run_dir / SUMMARY, {**summary, FINAL_EVAL: result})
    print(
        f"{config.task}, {config.method} at {steps} env steps, final evaluation: success {result['success_rate']:.2f} "
        f"+- {result['stderr']:.2f}, return {result['episode_return']:.1f} over {episodes} episodes "
        f"(seeds {result['seed']}..{result['seed'] + episodes - 1}), written to {run_dir / SUMMARY}"
    )
    return 0
