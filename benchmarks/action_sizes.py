"""How far a trained flat PPO-family run's hand moves, deterministic against sampled, per window of the episode.

    python benchmarks/action_sizes.py benchmarks/results/slippery_push/behaviour_prior/seed2 --episodes 20

The behaviour prior's deterministic evaluations (0.05-0.30 on Slippery Push at 1M) sit far below
its sampling policy on the same episodes (0.82-0.94, ``reskill evaluate --sample``). This prints,
for the run's last checkpoint on the same seeded episodes run both ways, the success at the last
step and the mean size of the commanded hand motion ``|action[:3]|`` per window of ``--window``
env steps (the policy's action as it leaves the policy: the behaviour prior's is clipped to
``[-1, 1]``, so at most ``sqrt(3)``; flat PPO's Gaussian is not, the env clips it): a
deterministic policy whose hand stalls after the first window shows as small sizes there. Reads
``ppo`` and ``behaviour_prior`` runs.
"""

from __future__ import annotations

import argparse

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from reskill_rl.cli.recipes import config_from_run
from reskill_rl.recipes import behaviour_prior, ppo
from reskill_rl.training.checkpoints import read_checkpoint
from reskill_rl.training.evaluation import eval_batch_size
from reskill_rl.training.flat import flat_dims, make_flat_env

AGENTS = {"ppo": ppo.PPOAgent, "behaviour_prior": behaviour_prior.BehaviourPriorAgent}
"""The recipes read here, and their agents."""


@torch.no_grad()
def action_sizes(run_dir: str, episodes: int, seed: int, window: int) -> dict[str, tuple[float, list[float]]]:
    """``"deterministic"``/``"sampled"`` -> (success rate, mean ``|action[:3]|`` per window of ``window`` env steps)
    over ``episodes`` episodes seeded ``seed + i``."""
    config = config_from_run(run_dir)
    algo = config.method
    if algo not in AGENTS:
        raise SystemExit(f"{run_dir} is a {algo} run; this reads {', '.join(AGENTS)} runs")
    agent = AGENTS[algo](config, *flat_dims(config))
    agent.load_state_dict(read_checkpoint(run_dir, algo)["agent"])
    env = make_flat_env(config, seed, eval_batch_size(episodes, config.num_envs))
    n = env.batch_size.numel()
    out = {}
    try:
        for name, exploration in (
            ("deterministic", ExplorationType.DETERMINISTIC),
            ("sampled", ExplorationType.RANDOM),
        ):
            torch.manual_seed(seed)
            success, sizes = [], []
            for r in range(-(-episodes // n)):
                env.set_seed(seed + r * n)
                with set_exploration_type(exploration):
                    rollout = env.rollout(config.episode_steps, agent.policy, break_when_any_done=False)
                success.append(rollout["next", "is_success"][:, -1].float().reshape(-1))
                sizes.append(rollout["action"][..., :3].norm(dim=-1))  # [n, T]
            size = torch.cat(sizes)[:episodes].mean(0)
            windows = [float(size[t : t + window].mean()) for t in range(0, len(size), window)]
            out[name] = (float(torch.cat(success)[:episodes].mean()), windows)
    finally:
        env.close()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", nargs="+")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=2_000_003)
    parser.add_argument("--window", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(1)
    for run_dir in args.run_dirs:
        for name, (success, windows) in action_sizes(run_dir, args.episodes, args.seed, args.window).items():
            print(
                f"{run_dir} {name:>13}: success {success:.2f}, |action xyz| per {args.window} steps "
                + " ".join(f"{w:.2f}" for w in windows)
            )


if __name__ == "__main__":
    main()
