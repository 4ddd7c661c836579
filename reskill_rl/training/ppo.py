"""PPO pieces every PPO recipe shares: TorchRL's ``ClipPPOLoss`` with its ``GAE``, the optimiser,
and SpinningUp-style minibatch epochs over one collected batch."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from torchrl.data import SamplerWithoutReplacement, TensorDictReplayBuffer, TensorStorage
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from reskill_rl.agent.networks import project_log_stds_
from reskill_rl.training.config import PPOConfig


def make_loss(actor, value, cfg: PPOConfig, action_key: str, log_prob_key: str, steps_key=None):
    """``ClipPPOLoss`` and its ``GAE``; ``steps_key`` makes GAE discount by ``gamma ** steps``."""
    loss = ClipPPOLoss(
        actor,
        value,
        clip_epsilon=cfg.clip_epsilon,
        entropy_coeff=cfg.entropy_coeff,
        critic_coeff=cfg.critic_coeff,
        loss_critic_type="l2",
        normalize_advantage=True,
    )
    loss.set_keys(action=action_key, sample_log_prob=log_prob_key)
    advantage = GAE(gamma=cfg.gamma, lmbda=cfg.gae_lambda, value_network=value, average_gae=False)
    if steps_key is not None:
        advantage.set_keys(steps_to_next_obs=steps_key)
    return loss, advantage


def make_optimizer(actor, value, cfg: PPOConfig) -> torch.optim.Adam:
    """One Adam over actor and critic, at ``cfg.lr`` and ``cfg.critic_lr``."""
    return torch.optim.Adam(
        [{"params": actor.parameters(), "lr": cfg.lr}, {"params": value.parameters(), "lr": cfg.critic_lr}]
    )


def ppo_update(
    loss: ClipPPOLoss, optimizer: torch.optim.Optimizer, batch: TensorDictBase, cfg: PPOConfig
) -> dict[str, float]:
    """Up to ``cfg.epochs`` passes of ``cfg.minibatches`` minibatches over ``batch`` (flat, advantages
    already computed), stopping once ``kl_approx > 1.5 * cfg.target_kl``, each step followed by
    projecting the actor's log-stds into their range (:func:`~reskill_rl.agent.networks.project_log_stds_`);
    returns the mean of each loss output and ``epochs``, the passes made."""
    batch = batch.reshape(-1)
    size = max(1, math.ceil(batch.numel() / cfg.minibatches))
    # compilable: plain tensors for the buffer's counters instead of multiprocessing.Values, each of
    # which holds a named semaphore (five per buffer, two buffers per update; a killed run leaked
    # them into /dev/shm); the minibatches and the random stream are the same
    buffer = TensorDictReplayBuffer(
        storage=TensorStorage(batch, compilable=True),
        sampler=SamplerWithoutReplacement(),
        batch_size=size,
        compilable=True,
    )
    params = [p for group in optimizer.param_groups for p in group["params"]]
    totals: dict[str, float] = {}
    count = epochs = 0
    stop = False
    while epochs < cfg.epochs and not stop:
        epochs += 1
        for minibatch in buffer:
            out = loss(minibatch)
            if cfg.target_kl is not None and float(out["kl_approx"]) > 1.5 * cfg.target_kl:
                stop = True  # this minibatch's step would move the policy too far
                break
            total = out["loss_objective"] + out["loss_critic"] + out.get("loss_entropy", 0.0)
            optimizer.zero_grad()
            total.backward()
            torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
            optimizer.step()
            project_log_stds_(loss.actor_network)
            for key, value in out.items():
                if value.numel() == 1:
                    totals[key] = totals.get(key, 0.0) + float(value.detach())
            count += 1
    return {**{key: value / max(count, 1) for key, value in totals.items()}, "epochs": float(epochs)}
