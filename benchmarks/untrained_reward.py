"""How often the untrained ReSkill agent is rewarded, with the residual off and fully on.

    python benchmarks/untrained_reward.py --task pyramid_stack --skills block_ref --episodes 400

Under a sparse reward the high level learns only from rewarded episodes, so their share in the
first batches bounds how soon it can learn. For each setting the untrained agent of the task's
recipe (the high level's initial Gaussian over the prior's base space; the residual at its
initial mean, about 0, with the given std, its gate fully open) runs the same seeded episodes
stochastically, as a first training batch would, and the table reports the share of episodes
with any reward, the rewarded steps per episode and the success test at the last step. The
measurement behind ``recipes/overlays/late_gate.yaml`` (docs/agent.md); with ``--no-prior``,
the same for the ``reskill_no_prior`` ablation's untrained agent (docs/baselines.md).
"""

from __future__ import annotations

import argparse
import math

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from reskill_rl import keys
from reskill_rl.modules import load_skill_model
from reskill_rl.training.reskill import Agent, make_skill_env, skills_path
from reskill_rl.training.reskill_config import ReSkillConfig


@torch.no_grad()
def untrained_reward(
    task: str,
    skills: str,
    residual_std: float | None,
    episodes: int,
    seed: int,
    overlays: tuple[str, ...] = (),
    prior: bool = True,
) -> dict[str, float]:
    """Rewarded-episode share, rewarded steps per episode and final success of the untrained
    agent on ``episodes`` episodes seeded ``seed + i``; ``residual_std=None``: residual off.
    ``overlays``: yaml files applied over the task's recipe, as ``reskill train --config``;
    ``prior=False``: the ``reskill_no_prior`` ablation's agent (its Gaussian over the latent ``z``)."""
    torch.manual_seed(seed)
    overrides = dict(residual=False) if residual_std is None else dict(ll={"init_log_std": math.log(residual_std)})
    config = ReSkillConfig.for_task(task, overlays, skills=skills, prior=prior, **overrides)
    skill_model, _ = load_skill_model(skills_path(config))
    agent = Agent(skill_model, config)
    agent.residual.gate.set_env_steps(10**12)  # fully on (w = 1) where the residual is enabled
    env = make_skill_env(config, skill_model, agent.residual, seed)
    rewards, successes = [], []
    try:
        for r in range(math.ceil(episodes / env.num_envs)):
            env.set_seed(seed + r * env.num_envs)
            with set_exploration_type(ExplorationType.RANDOM):
                rollout = env.rollout(
                    math.ceil(env.episode_steps / env.horizon), agent.policy, break_when_any_done=False
                )
            inner = rollout.get(("next", keys.INNER))  # [N, T, H]
            valid = inner.get(keys.VALID).squeeze(-1).flatten(1)
            rewards.append((inner.get("reward").squeeze(-1).flatten(1) * valid).sum(1))
            successes.append(rollout.get(("next", keys.SUCCESS))[:, -1, 0].float())
    finally:
        env.close()
    reward, success = torch.cat(rewards)[:episodes], torch.cat(successes)[:episodes]
    return {
        "rewarded_episodes": float((reward > 0).float().mean()),
        "rewarded_steps": float(reward.mean()),
        "success": float(success.mean()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="pyramid_stack")
    parser.add_argument("--skills", default="block_ref", help="shipped skill model name or path")
    parser.add_argument(
        "--residual-std", default="0.2", help="comma-separated residual stds to compare with residual off"
    )
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--config", action="append", default=[], help="a yaml overlay of the recipe (repeatable)")
    parser.add_argument("--no-prior", action="store_true", help="the reskill_no_prior ablation's untrained agent")
    args = parser.parse_args()
    torch.set_num_threads(1)
    settings = {"residual off": None} | {f"residual std {std}": float(std) for std in args.residual_std.split(",")}
    overlays = "".join(f", {path}" for path in args.config)
    ablation = ", no prior" if args.no_prior else ""
    print(f"{args.task}, skills {args.skills}{overlays}{ablation}, {args.episodes} episodes per setting\n")
    print("| setting | rewarded episodes | rewarded steps per episode | success at the end |\n|---|---|---|---|")
    for name, std in settings.items():
        row = untrained_reward(
            args.task, args.skills, std, args.episodes, args.seed, tuple(args.config), not args.no_prior
        )
        print(
            f"| {name} | {row['rewarded_episodes']:.3f} | {row['rewarded_steps']:.3f} | {row['success']:.3f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
