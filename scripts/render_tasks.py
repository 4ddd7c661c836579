"""Render one frame of every registered reskill task into a grid: ``docs/images/tasks.png``.

Usage: ``MUJOCO_GL=egl python scripts/render_tasks.py [--out docs/images/tasks.png] [--seed 0]``
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from reskill_rl.envs.registration import TASKS  # noqa: E402

CAMERA = {"distance": 1.6, "azimuth": 150.0, "elevation": -35.0, "lookat": (1.45, 0.75, 0.42)}


def render(env_id: str, seed: int, size: int):
    env = gym.make(env_id, render_mode="rgb_array", width=size, height=size)
    env.reset(seed=seed)
    viewer = env.unwrapped.mujoco_renderer._get_viewer("rgb_array")
    for key, value in CAMERA.items():
        if key == "lookat":
            viewer.cam.lookat[:] = value
        else:
            setattr(viewer.cam, key, value)
    frame = env.render()
    env.close()
    return frame


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/images/tasks.png")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--size", type=int, default=400)
    args = parser.parse_args()
    fig, axes = plt.subplots(2, 3, figsize=(12, 8.4))
    for ax, env_id in zip(axes.ravel(), TASKS, strict=False):  # 2 x 3 axes: the six Fetch tasks, not the kitchen
        ax.imshow(render(env_id, args.seed, args.size))
        ax.set_title(env_id, fontsize=11)
        ax.axis("off")
    fig.tight_layout()
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
