"""HAC's learning side (Levy et al., ICLR 2019): per level a deterministic actor and a critic bounded
to ``[-H, 0]``, TorchRL's ``DDPGLoss`` with its TD(0) target clipped to that bound, and the rounds
of updates; the acting side is :mod:`reskill_rl.agent.hac`. ``config`` is the HAC recipe's
``HACConfig`` (``recipes/hac.py``)."""

from __future__ import annotations

from typing import Any

import torch
from tensordict.nn import TensorDictModule
from torch import Tensor, nn
from torchrl.data import TensorDictReplayBuffer
from torchrl.envs import EnvBase
from torchrl.modules import ValueOperator
from torchrl.objectives import DDPGLoss, SoftUpdate
from torchrl.objectives.value import TD0Estimator

from reskill_rl import keys
from reskill_rl.agent.hac import HACPolicy, SubgoalBox
from reskill_rl.agent.networks import StateMLP
from reskill_rl.modules import StateNormalizer
from reskill_rl.training.flat import fit_normalizer


class BoundedQ(nn.Module):
    """``(state [.., S], action [.., A]) -> -bound * sigmoid(MLP) [.., 1]``: a Q-value in ``[-bound, 0]``,
    as HAC's critics (Levy et al.'s code)."""

    def __init__(self, mlp: StateMLP, bound: float) -> None:
        super().__init__()
        self.mlp, self.bound = mlp, float(bound)

    def forward(self, state: Tensor, action: Tensor) -> Tensor:
        return -self.bound * torch.sigmoid(self.mlp(state, action))


class ClippedTD0Estimator(TD0Estimator):
    """TorchRL's TD(0) target ``r + gamma * (1 - terminal) * Q'(s', pi'(s'))``, clipped to
    ``[-bound, 0]``: HAC's target bound (the one line TorchRL's estimators do not have)."""

    def __init__(self, *, bound: float, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.bound = float(bound)

    def value_estimate(self, tensordict, target_params=None, next_value=None, **kwargs):
        return super().value_estimate(tensordict, target_params, next_value, **kwargs).clamp(-self.bound, 0.0)


class Level(nn.Module):
    """One level of HAC: a deterministic actor ``state [S] -> action [A]`` in ``[-1, 1]`` (tanh), a
    critic ``(state, action) -> state_action_value [1]`` in ``[-H, 0]`` and :attr:`loss`, TorchRL's
    ``DDPGLoss`` over them with target copies of both (in this module's ``state_dict``)."""

    def __init__(self, normalizer: StateNormalizer, action_dim: int, config: Any) -> None:
        super().__init__()
        self.net = nn.Sequential(StateMLP(normalizer, 0, action_dim, config.hidden, config.activation), nn.Tanh())
        self.actor = TensorDictModule(self.net, in_keys=[keys.STATE], out_keys=["action"])
        critic = BoundedQ(StateMLP(normalizer, action_dim, 1, config.hidden, config.activation), config.subgoal_horizon)
        self.qvalue = ValueOperator(critic, in_keys=[keys.STATE, "action"], out_keys=["state_action_value"])
        self.loss: DDPGLoss | None = None

    def make_loss(self, config: Any) -> DDPGLoss:
        """The loss (call once the normaliser is fitted: the targets copy its statistics)."""
        self.loss = DDPGLoss(self.actor, self.qvalue, loss_function="l2", delay_actor=True, delay_value=True)
        estimator = ClippedTD0Estimator(
            bound=config.subgoal_horizon, gamma=config.gamma, value_network=self.loss.actor_critic
        )
        estimator.set_keys(value="state_action_value", reward="reward", done="done", terminated="terminated")
        self.loss._value_estimator = (
            estimator  # what make_value_estimator sets (nn.Module's setattr bypasses the property)
        )
        return self.loss

    def make_optimizer(self, lr: float) -> torch.optim.Adam:
        """One Adam over the actor's and the critic's weights (``DDPGLoss``'s actor loss reads the
        critic detached), not the normaliser's buffers."""
        params = [
            p
            for group in (self.loss.actor_network_params, self.loss.value_network_params)
            for p in group.values(True, True)
            if p.requires_grad
        ]
        return torch.optim.Adam(params, lr=lr)


class HACAgent(nn.Module):
    """The state normaliser and the two levels: ``low`` (actions ``[A]``, the env's) and ``high``
    (subgoals ``[G]``, as actions of :attr:`box`)."""

    def __init__(self, state_dim: int, action_dim: int, config: Any) -> None:
        super().__init__()
        self.box = SubgoalBox(config.subgoal_centre, config.subgoal_half_range)
        self.normalizer = StateNormalizer(state_dim)
        self.low = Level(self.normalizer, action_dim, config)
        self.high = Level(self.normalizer, self.box.dim, config)

    def fit_normalizer(self, env: EnvBase, steps: int) -> None:
        """Fit the normaliser on random-action states; its goal slot (the task goal or a subgoal)
        is normalised by the subgoal box instead, so relabelled goals and subgoals are seen even on
        a task whose own goal never moves."""
        fit_normalizer(self.normalizer, env, steps)
        g = self.box.dim
        loc, scale, constant = (
            self.normalizer.loc.clone(),
            self.normalizer.scale.clone(),
            self.normalizer.constant.clone(),
        )
        loc[-g:], scale[-g:], constant[-g:] = self.box.centre, self.box.half_range, False
        self.normalizer.set_stats(loc, scale, constant)

    def policy(self, config: Any) -> HACPolicy:
        """A fresh :class:`HACPolicy` over both actors (each policy keeps its own envs' subgoals)."""
        return HACPolicy(
            self.high.net,
            self.low.net,
            self.box,
            config.subgoal_horizon,
            config.subgoal_threshold,
            (config.noise_high, config.noise_low),
            config.random_action_prob,
            config.test_prob,
        )


def ddpg_update(
    loss: DDPGLoss, optimizer: torch.optim.Optimizer, target: SoftUpdate, buffer: TensorDictReplayBuffer, updates: int
) -> dict[str, float]:
    """``updates`` gradient steps on minibatches from ``buffer``, each followed by the targets' soft
    update; returns the mean ``loss_actor``, ``loss_value`` and ``pred_value`` (the critic's mean Q)."""
    totals: dict[str, float] = {}
    for _ in range(updates):
        out = loss(buffer.sample())
        optimizer.zero_grad()
        (out["loss_actor"] + out["loss_value"]).backward()
        optimizer.step()
        target.step()
        for key in ("loss_actor", "loss_value", "pred_value"):
            totals[key] = totals.get(key, 0.0) + float(out[key].detach().mean())  # pred_value: per transition
    return {key: value / updates for key, value in totals.items()}


def update_levels(
    losses: dict[str, DDPGLoss],
    optimizers: dict[str, torch.optim.Optimizer],
    targets: dict[str, SoftUpdate],
    buffers: dict[str, TensorDictReplayBuffer],
    updates: int,
) -> dict[str, float]:
    """:func:`ddpg_update` at each level (the dicts' keys: ``low``, ``high``); returns ``hac/<level>/<loss>``."""
    scalars = {}
    for level in losses:
        result = ddpg_update(losses[level], optimizers[level], targets[level], buffers[level], updates)
        scalars.update({f"hac/{level}/{k}": v for k, v in result.items()})
    return scalars
