"""``reskill evaluate``: a trained ReSkill run's success on seeded episodes, how they ended, a video."""

from __future__ import annotations

import argparse


def add_parser(commands: argparse._SubParsersAction) -> None:
    evaluate = commands.add_parser("evaluate", help="success rate of a trained ReSkill run, and a video")
    evaluate.add_argument("run_dir", metavar="RUN", help="a run folder of reskill train")
    evaluate.add_argument("--episodes", type=int, default=50)
    evaluate.add_argument("--seed", type=int, default=2_000_003, help="first episode's seed (apart from training's)")
    evaluate.add_argument("--video", default=None, help="write one episode as a GIF here")
    evaluate.add_argument("--outcomes", action="store_true",
                          help="also say how each episode ended (the task's words: e.g. Pyramid Stack's 'held in the air')")
    evaluate.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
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
