"""Pictures that show at a glance whether a skill model is any good.

- :func:`plot_reconstructions`: held-out windows, the path the demonstrated actions command
  beside the path the decoded actions command (each action moves the gripper's target by
  5 cm per unit, so the commanded path is ``grip_0 + 0.05 * cumsum(a[:, :3])``).
- :func:`plot_prior_skills`: skills sampled from the prior, ``z = f^-1(g, s_0)`` with
  ``g ~ N(0, I)``, executed closed-loop in the collection env from a few start states (the shape
  of the paper's Figure 7a): good skills head for the object, and differ from each other.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

import reskill_rl  # noqa: E402, F401  (registers the ids)
from reskill_rl.controllers.base import METRES_PER_ACTION  # noqa: E402
from reskill_rl.data.dataset import ACTIONS, STATES, SkillDataset  # noqa: E402
from reskill_rl.data.episodes import flat_state  # noqa: E402
from reskill_rl.envs.registration import env_class  # noqa: E402
from reskill_rl.modules import SkillModel  # noqa: E402


@torch.no_grad()
def plot_reconstructions(
    model: SkillModel, data: SkillDataset, path: str | Path, windows: int = 8, seed: int = 0
) -> Path:
    """True vs decoded commanded gripper paths (xy) of ``windows`` held-out windows."""
    model.eval()
    batch = data.sample(windows, torch.Generator().manual_seed(seed))
    states, actions = batch[STATES], batch[ACTIONS]
    z_loc, _ = model.encoder(states, actions)
    decoded = model.decoder(z_loc, states)
    grip = env_class(data.manifest["config"]["env_id"]).layout.slice("grip_pos")
    start = states[:, :1, grip]
    true_path = torch.cat([start, start + METRES_PER_ACTION * actions[..., :3].cumsum(1)], 1)
    decoded_path = torch.cat([start, start + METRES_PER_ACTION * decoded[..., :3].cumsum(1)], 1)
    mse = float(((decoded - actions.clamp(-1, 1)) ** 2).mean())
    cols = 4
    fig, axes = plt.subplots(-(-windows // cols), cols, figsize=(3.2 * cols, 3.0 * -(-windows // cols)), squeeze=False)
    for i, ax in enumerate(axes.ravel()):
        if i >= windows:
            ax.axis("off")
            continue
        ax.plot(*true_path[i, :, :2].T.numpy(), "o-", color="black", ms=3, label="demonstrated")
        ax.plot(*decoded_path[i, :, :2].T.numpy(), "s--", color="tab:orange", ms=3, label="decoded")
        ax.set_aspect("equal", adjustable="datalim")
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"Held-out windows: commanded gripper path (xy, m), true vs decoded; action MSE {mse:.4f}")
    fig.tight_layout()
    return _save(fig, path)


@torch.no_grad()
def plot_prior_skills(
    model: SkillModel, env_id: str, path: str | Path, starts: int = 4, skills: int = 10, seed: int = 0
) -> Path:
    """Gripper paths (xy) of prior-sampled skills run closed-loop in ``env_id`` from ``starts`` states."""
    model.eval()
    env = gym.make(env_id)
    layout = env_class(env_id).layout
    grip, obj = layout.slice("grip_pos"), layout.slice("object_pos")
    generator = torch.Generator().manual_seed(seed)
    fig, axes = plt.subplots(1, starts, figsize=(3.6 * starts, 3.6), squeeze=False)
    for ax, start in zip(axes[0], range(starts), strict=True):
        for k in range(skills):
            obs, _ = env.reset(seed=seed * 1000 + start)
            state = torch.as_tensor(flat_state(obs), dtype=torch.float32)
            z = model.prior.sample(state.unsqueeze(0), generator)
            states = [state]
            for _ in range(model.horizon):
                action = model.decoder(z, states[-1].unsqueeze(0))[0]
                obs, *_ = env.step(action.numpy().astype(np.float64))
                states.append(torch.as_tensor(flat_state(obs), dtype=torch.float32))
            trace = torch.stack(states)
            ax.plot(*trace[:, grip][:, :2].T.numpy(), color=plt.cm.viridis(k / skills), lw=1.2)
        ax.scatter(*trace[0, grip][:2].numpy(), color="black", marker="o", s=40, label="gripper start", zorder=3)
        ax.scatter(*trace[0, obj][:2].numpy(), color="tab:red", marker="s", s=60, label="object", zorder=3)
        ax.set_aspect("equal", adjustable="datalim")
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{skills} prior skills (g ~ N(0, I), z = f^-1(g, s_0)) per start state, run in {env_id}")
    fig.tight_layout()
    env.close()
    return _save(fig, path)


def draw_skill_pictures(model_path: Path, val: SkillDataset, env_id: str) -> list[Path]:
    """Both pictures of the trained model at ``model_path`` beside it (``reconstruction.png``,
    ``prior_skills.png``), for states with a gripper position (they draw its paths); else none.
    ``reskill train-skills`` passes this to :func:`~reskill_rl.training.skills.train_skills`."""
    if "grip_pos" not in env_class(env_id).layout.names():
        return []
    from reskill_rl.modules import load_skill_model

    trained, _ = load_skill_model(model_path)
    return [
        plot_reconstructions(trained, val, model_path.parent / "reconstruction.png"),
        plot_prior_skills(trained, env_id, model_path.parent / "prior_skills.png"),
    ]


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
