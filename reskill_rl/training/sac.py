"""SAC pieces every SAC recipe shares (flat SAC, SPiRL's high level): the settings of the learner,
one Adam over TorchRL's ``SACLoss`` and the round of updates on a replay buffer."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torchrl.data import TensorDictReplayBuffer
from torchrl.objectives import SACLoss, SoftUpdate


@dataclass
class SACSettings:
    """What a SAC learner needs, shared by flat SAC (``recipes/sac.py``, per env step) and
    SPiRL's high level (``recipes/spirl.py``, per skill); each sets its own defaults.

    Attributes:
        frames_per_batch: steps collected between two rounds of updates (over all envs, a
            multiple of ``num_envs``). utd_ratio: gradient updates per collected step.
        batch_size: transitions per update. buffer_size: replay capacity in transitions.
        update_after: env steps before the first update.
        gamma: discount per step. tau: target networks' soft-update rate.
        lr: Adam's learning rate (actor, critics, temperature). alpha_init: the starting temperature.
        hidden, activation: actor and Q MLPs.
    """

    frames_per_batch: int = 50
    utd_ratio: float = 1.0
    batch_size: int = 256
    buffer_size: int = 1_000_000
    update_after: int = 1_000
    gamma: float = 0.99
    tau: float = 0.005
    lr: float = 3e-4
    alpha_init: float = 1.0
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    activation: str = "relu"

    def check_sac_settings(self, num_envs: int, what: str) -> None:
        """Raise a ``ValueError`` naming ``what`` (the recipe) if a setting is out of range."""
        if self.frames_per_batch < 1 or self.frames_per_batch % num_envs:
            raise ValueError(
                f"frames_per_batch ({self.frames_per_batch}) must be a positive multiple of num_envs ({num_envs})"
            )
        if not (
            self.utd_ratio > 0
            and self.batch_size >= 1
            and self.buffer_size >= self.batch_size
            and 0 < self.gamma <= 1
            and 0 < self.tau <= 1
            and self.lr > 0
            and self.alpha_init > 0
            and self.update_after >= 0
        ):
            raise ValueError(
                f"bad {what} config: utd_ratio, lr, alpha_init > 0; buffer_size >= batch_size >= 1; "
                f"gamma, tau in (0, 1]; update_after >= 0"
            )


def sac_update(
    loss: SACLoss, optimizer: torch.optim.Optimizer, target: SoftUpdate, buffer: TensorDictReplayBuffer, updates: int
) -> dict[str, float]:
    """``updates`` gradient steps on minibatches from ``buffer``, each followed by the targets' soft
    update; returns the mean ``loss_actor``, ``loss_qvalue``, ``loss_alpha``, ``alpha`` and ``entropy``."""
    totals: dict[str, float] = {}
    for _ in range(updates):
        out = loss(buffer.sample())
        total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]  # actor loss reads detached Q-params
        optimizer.zero_grad()
        total.backward()
        optimizer.step()
        target.step()
        for key in ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy"):
            totals[key] = totals.get(key, 0.0) + float(out[key].detach())
    return {key: value / max(updates, 1) for key, value in totals.items()}


def make_optimizer(loss: SACLoss, lr: float) -> torch.optim.Adam:
    """One Adam over the actor's, the Q-nets' and the temperature's parameters."""

    def trainable(params):
        return [p for p in params.values(True, True) if p.requires_grad]  # not the normaliser's buffers

    return torch.optim.Adam(
        [
            {"params": trainable(loss.actor_network_params)},
            {"params": trainable(loss.qvalue_network_params)},
            {"params": [loss.log_alpha]},
        ],
        lr=lr,
    )
