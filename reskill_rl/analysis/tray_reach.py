"""Why Table Cleanup is (or is not) rewarded: how high exploring skills carry the block near the tray.

The tray's rim stands about 5 cm above its base (``reskill_rl.envs.scene.Tray``); to enter, the
block's centre must pass over the rim at least half a block higher, while the paper's
pick-and-place demonstrations carry it 3 cm above the table. This module runs the *untrained*
agent of a ReSkill config (the high level's initial Gaussian over the prior's base space, the
residual at its initial std, fully gated in) on seeded episodes and reports, per episode, the
block's highest point over the tray's footprint and anywhere, and whether it ever entered.

Heights are of the block's centre above its resting height on the table (m). Everything is read
from the skill env's inner steps, so it is exactly what a training batch would contain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from reskill_rl import keys
from reskill_rl.envs.layout import BLOCK_LAYOUT
from reskill_rl.envs.scene import BLOCK_HALF, TABLE_TOP_Z, Tray

BLOCK_REST_Z = TABLE_TOP_Z + BLOCK_HALF


@dataclass(frozen=True)
class TrayReach:
    """Per-episode statistics of exploration near the tray (arrays ``[episodes]``).

    Attributes:
        max_lift: the block's highest point of the episode, above its resting height (m).
        max_lift_near: the same, only where the block is over the tray's footprint, rim
            included, widened by one block (m; 0 when it never comes near).
        clears_rim: the block was over the footprint with its bottom above the rim.
        rewarded_steps: steps with reward 1 in the episode.
        success: the task's success test at the episode's last step.
        lift_to_clear: the lift the block's centre needs to pass over the rim (m), one number.
    """

    max_lift: np.ndarray
    max_lift_near: np.ndarray
    clears_rim: np.ndarray
    rewarded_steps: np.ndarray
    success: np.ndarray
    lift_to_clear: float

    def summary(self) -> dict[str, float]:
        """Means and percentiles over episodes (heights in cm)."""
        near = self.max_lift_near[self.max_lift_near > 0]
        pct = lambda a, q: float(np.percentile(a, q) * 100) if len(a) else float("nan")  # noqa: E731
        return {
            "episodes": len(self.max_lift),
            "lift_p50_cm": pct(self.max_lift, 50),
            "lift_p95_cm": pct(self.max_lift, 95),
            "lift_max_cm": pct(self.max_lift, 100),
            "near_tray": float(np.mean(self.max_lift_near > 0)),
            "near_lift_p95_cm": pct(near, 95),
            "near_lift_max_cm": pct(near, 100),
            "clears_rim": float(self.clears_rim.mean()),
            "rewarded_episodes": float(np.mean(self.rewarded_steps > 0)),
            "success": float(self.success.mean()),
            "lift_to_clear_cm": self.lift_to_clear * 100,
        }


@torch.no_grad()
def tray_reach(env, policy, episodes: int, seed: int, tray: Tray = Tray()) -> TrayReach:
    """Run ``policy`` (a ``ReSkillPolicy``) stochastically on ``episodes`` episodes of the Table
    Cleanup skill env ``env``, seeded ``seed + i``, and measure how its block moves near ``tray``."""
    block = BLOCK_LAYOUT.slice("object_pos")
    centre = torch.tensor(tray.centre)
    near_half = tray.outer_half + 2 * BLOCK_HALF
    clear_z = tray.rim_z + BLOCK_HALF
    skills = math.ceil(env.episode_steps / env.horizon)
    parts: dict[str, list[torch.Tensor]] = {k: [] for k in ("lift", "near", "clears", "rewarded", "success")}
    for r in range(math.ceil(episodes / env.num_envs)):
        env.set_seed(seed + r * env.num_envs)
        with set_exploration_type(ExplorationType.RANDOM):
            rollout = env.rollout(skills, policy, break_when_any_done=False)
        inner = rollout.get(("next", keys.INNER))  # [N, T, H]
        valid = inner.get(keys.VALID).squeeze(-1).flatten(1)  # [N, T*H]
        position = inner.get(keys.NEXT_STATE)[..., block].flatten(1, 2)  # [N, T*H, 3]
        lift = torch.where(valid, position[..., 2] - BLOCK_REST_Z, torch.zeros(()))
        over = ((position[..., :2] - centre).abs() < near_half).all(-1) & valid
        inside = ((position[..., :2] - centre).abs() < tray.outer_half).all(-1) & valid
        parts["lift"].append(lift.max(1).values)
        parts["near"].append(torch.where(over, lift, torch.zeros(())).max(1).values.clamp(min=0))
        parts["clears"].append((inside & (position[..., 2] > clear_z)).any(1))
        parts["rewarded"].append((inner.get("reward").squeeze(-1).flatten(1) * valid).sum(1))
        parts["success"].append(rollout.get(("next", keys.SUCCESS))[:, -1, 0])
    cat = {k: torch.cat(v)[:episodes].numpy() for k, v in parts.items()}
    return TrayReach(
        cat["lift"], cat["near"], cat["clears"], cat["rewarded"], cat["success"], lift_to_clear=clear_z - BLOCK_REST_Z
    )
