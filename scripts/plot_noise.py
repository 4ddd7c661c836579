"""Plot a few noisy end-effector paths of a scripted controller beside its clean one.

Usage: ``python scripts/plot_noise.py [--out docs/images/noise.png]``. Left: the reference's
noise (the default); right: a stronger setting (larger amplitude, faster, random offset), to show
what the parameters do. Same episode (block, goal, start) in every path.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import reskill_rl  # noqa: E402, F401
from reskill_rl.controllers import PerlinNoise, PerlinNoiseConfig, make_controller  # noqa: E402
from reskill_rl.data.episodes import run_episode  # noqa: E402
from reskill_rl.envs import BLOCK_LAYOUT  # noqa: E402

SETTINGS = {
    "reference noise (default)": PerlinNoiseConfig(),
    "amplitude 0.5, time scale 0.005, random offset": PerlinNoiseConfig(
        amplitude=0.5, time_scale=0.005, random_offset=True
    ),
}


def paths(controller: str, noise: PerlinNoiseConfig | None, noise_seeds, reset_seed: int = 3):
    """Gripper-and-block states of one episode (``reset_seed``), once per noise seed."""
    env = gym.make("reskill/FetchBlockSkills-v0")
    horizon = env.spec.max_episode_steps
    out = []
    for seed in noise_seeds:
        sequence = PerlinNoise(horizon, np.random.default_rng(seed), noise) if noise is not None else None
        out.append(run_episode(env, make_controller(controller), reset_seed, sequence, stop_on_success=False).states)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/images/noise.png")
    parser.add_argument("--controller", default="pick_place")
    args = parser.parse_args()
    grip, block, goal = BLOCK_LAYOUT.slice("grip_pos"), BLOCK_LAYOUT.slice("object_pos"), BLOCK_LAYOUT.slice("goal")
    fig, axes = plt.subplots(1, 2, figsize=(10, 5), sharex=True, sharey=True)
    clean = paths(args.controller, None, [0])[0]
    for ax, (title, noise) in zip(axes, SETTINGS.items(), strict=True):
        for states in paths(args.controller, noise, range(1, 7)):
            ax.plot(states[:, grip][:, 0], states[:, grip][:, 1], color="tab:orange", alpha=0.6, lw=1)
        ax.plot(clean[:, grip][:, 0], clean[:, grip][:, 1], color="black", lw=2, label="clean")
        ax.plot([], [], color="tab:orange", label="noisy (6 noise seeds)")
        ax.scatter(*clean[0, block][:2], marker="s", s=80, color="tab:red", label="block start")
        ax.scatter(*clean[0, goal][:2], marker="*", s=160, color="tab:green", label="goal")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("x (m)")
        ax.set_aspect("equal")
    axes[0].set_ylabel("y (m)")
    axes[0].legend(fontsize=8, loc="best")
    fig.suptitle(f"End-effector paths of the {args.controller} controller, same episode")
    fig.tight_layout()
    fig.savefig(args.out, dpi=90)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
