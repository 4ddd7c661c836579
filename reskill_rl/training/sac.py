"""SAC pieces every SAC recipe shares (flat SAC, SPiRL's high level): the settings of the learner,
one Adam over TorchRL's ``SACLoss``, the round of updates on a replay buffer and the loss's
optional capture into one graph (:func:`compile_loss`)."""

from __future__ import annotations

import warnings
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


LOSS_COMPILE = ("aot_eager", "none")
"""What :func:`compile_loss` accepts."""


def compile_loss(loss: SACLoss, mode: str) -> SACLoss:
    """Capture ``loss``'s forward into one graph, in place (``nn.Module.compile``), per ``mode``; returns ``loss``.

    ``"aot_eager"``: TorchDynamo traces ``SACLoss.forward`` (the TensorDict bookkeeping, the
    functional calls, the vmap over the Q-nets) once into a graph of ATen ops, which AOTAutograd
    runs forward and backward with the kernels eager mode calls: the same arithmetic in the same
    order, bit-identical (``tests/test_sac_update.py``), less Python around it (benchmarks/README.md,
    "the SAC update, captured"). The graph is made at the first call (seconds) and guarded, so a
    change the trace depends on (shapes, keys, modules) makes a new one; ``state_dict`` and
    checkpoints are unchanged. Not Inductor, TorchRL's ``sota-implementations/sac`` choice: its
    fused kernels change the rounding, and on this CPU it was slower than eager. ``"none"``: eager."""
    if mode not in LOSS_COMPILE:
        raise ValueError(f"compile must be one of {LOSS_COMPILE}, got {mode!r}")
    if mode != "none":
        # tensordict 0.14 reads a Dynamo flag that torch 2.13 deprecated, and warns at every trace
        deprecated_flag = r"torch\._dynamo\.config\.inline_inbuilt_nn_modules"
        warnings.filterwarnings("ignore", message=deprecated_flag, category=FutureWarning)
        loss.compile(backend=mode, isolate_recompiles=True)  # its own cache: other compiled modules don't count
    return loss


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
