"""The agent's policies and critics: small MLPs over normalised states.

Both levels follow the SpinningUp PPO the paper uses: separate actor and critic MLPs, and a
Gaussian policy whose standard deviation is a learned, state-independent parameter (clamped to
``std_range``, as in the reference). TorchRL's ``AddStateIndependentNormalScale`` has only a lower
bound, hence :class:`GaussianHead`. States pass through the skill model's frozen
:class:`~reskill_rl.modules.StateNormalizer` (fitted on the demonstrations), so raw positions in
metres and velocities in m/step reach the MLPs on one scale.

Shapes: ``state [..., S]``, ``z [..., Z]``, ``decoded_action [..., A]``, ``g [..., Z]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule
from torch import Tensor, nn
from torchrl.modules import MLP, IndependentNormal, ProbabilisticActor

from reskill_rl import keys
from reskill_rl.agent.gate import ResidualGate
from reskill_rl.modules import StateNormalizer

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}
RESIDUAL_IN_KEYS = [keys.STATE, keys.SKILL_Z, keys.DECODED_ACTION]
"""What the residual policy and its critic read: ``(s_t, z, a'_t)`` (appendix B)."""


class StateMLP(nn.Module):
    """``MLP(concat(normalizer(state), *extras))``; the last layer starts at ``out_init_scale`` of its
    default size, so a fresh policy's mean is near 0 (the prior's mode, or no correction)."""

    def __init__(
        self,
        normalizer: StateNormalizer,
        extra_dim: int,
        out_dim: int,
        hidden: Sequence[int] = (64, 64),
        activation: str = "tanh",
        out_init_scale: float = 1.0,
    ) -> None:
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
        self.normalizer = normalizer
        self.net = MLP(
            in_features=normalizer.state_dim + extra_dim,
            out_features=out_dim,
            num_cells=list(hidden),
            activation_class=ACTIVATIONS[activation],
        )
        with torch.no_grad():
            last = self.net[-1]
            last.weight.mul_(out_init_scale)
            last.bias.zero_()

    def forward(self, state: Tensor, *extras: Tensor) -> Tensor:
        return self.net(torch.cat([self.normalizer(state), *extras], dim=-1))


class GaussianHead(nn.Module):
    """``(state, *extras) -> (loc, scale)``: a :class:`StateMLP` mean and a state-independent scale.

    Args:
        mean: the mean network; build it with a small ``out_init_scale`` (e.g. 0.01) so a fresh
            policy's mean is near 0.
        init_log_std: the starting ``log(scale)`` (the reference: -0.5, i.e. 0.61): one number for
            every action dimension, or one per dimension (e.g. a wider start for the gripper).
        std_range: the scale is clamped to it (the reference: (0.2, 1.0)).
    """

    def __init__(
        self, mean: StateMLP, init_log_std: float | Sequence[float] = -0.5, std_range: tuple[float, float] = (0.2, 1.0)
    ) -> None:
        super().__init__()
        low, high = std_range
        if not 0 < low <= high:
            raise ValueError(f"std_range must be 0 < low <= high, got {std_range}")
        self.mean = mean
        out = mean.net[-1].out_features
        start = torch.as_tensor(init_log_std, dtype=torch.float32)
        if start.ndim > 1 or start.numel() not in (1, out):
            raise ValueError(
                f"init_log_std must be a number or {out} numbers (one per action dimension), got {init_log_std!r}"
            )
        self.log_std = nn.Parameter(start.expand(out).clone())
        self.log_std_range = (math.log(low), math.log(high))

    def forward(self, state: Tensor, *extras: Tensor) -> tuple[Tensor, Tensor]:
        loc = self.mean(state, *extras)
        scale = self.log_std.clamp(*self.log_std_range).exp().expand_as(loc)
        return loc, scale

    @torch.no_grad()
    def project_log_std_(self) -> None:
        """Clamp the ``log_std`` parameter itself into ``std_range``, after each optimiser step.

        The forward pass's clamp alone (the reference's ``clip(exp(log_std), 0.2, 1.0)``) has a
        gradient of 0 outside the range, so a parameter that one step pushes past a bound stays
        there for good: the behaviour prior's PPO, which starts at std 1.0, the top, kept std 1.0
        on every dimension for all of a 1M-step run (log_std 0.0003-0.0018 at the end). On the
        bound the clamp's gradient is 1, so a projected parameter can move back.
        """
        self.log_std.clamp_(*self.log_std_range)


def project_log_stds_(module: nn.Module) -> None:
    """:meth:`GaussianHead.project_log_std_` for every :class:`GaussianHead` in ``module``."""
    for head in module.modules():
        if isinstance(head, GaussianHead):
            head.project_log_std_()


class ResidualPolicy(nn.Module):
    """The low-level policy ``pi_LL(delta | s_t, z, a'_t)`` and the gate ``w`` that scales it.

    :meth:`act` is the per-step path of :class:`~reskill_rl.agent.skill_transform.SkillTransform`
    (plain tensors, no TensorDict; ``SkillEnv`` runs the same in numpy,
    :class:`~reskill_rl.agent.numpy_step.NumpyResidual`); :func:`residual_actor` wraps the same
    head for TorchRL's ``ClipPPOLoss``.

    Args:
        noise_correlation: ``beta`` in ``[0, 1]``, the correlation of the exploration noise between
            consecutive inner steps of a skill (:meth:`next_noise`): one number for every action
            dimension, or one per dimension (e.g. ``[0, 0, 0, 1]``: the gripper's draw held for the
            skill, the position deltas' fresh each step). 0, the paper's, draws it afresh every
            step; 1 holds one draw for the whole skill.
    """

    def __init__(
        self, head: GaussianHead, gate: ResidualGate, noise_correlation: float | Sequence[float] = 0.0
    ) -> None:
        super().__init__()
        beta = torch.as_tensor(noise_correlation, dtype=torch.float32)
        out = head.log_std.numel()
        if beta.ndim > 1 or beta.numel() not in (1, out) or not bool(((beta >= 0) & (beta <= 1)).all()):
            raise ValueError(
                f"noise_correlation must be a number in [0, 1] or {out} of them (one per action "
                f"dimension), got {noise_correlation!r}"
            )
        self.head, self.gate = head, gate
        self.noise_correlation: float | Tensor = float(beta) if beta.ndim == 0 else beta  # [A] per dimension
        self.correlated = bool((beta > 0).any())

    def forward(self, state: Tensor, z: Tensor, decoded_action: Tensor) -> tuple[Tensor, Tensor]:
        return self.head(state, z, decoded_action)

    def next_noise(self, previous: Tensor | None, like: Tensor) -> Tensor:
        """The standard-normal noise ``eps_t`` of an inner step, shaped ``like`` ``[..., A]``.

        An AR(1) process over a skill's steps: ``eps_0 ~ N(0, I)`` (``previous`` is ``None``),
        ``eps_t = beta * eps_{t-1} + sqrt(1 - beta^2) * xi_t``. Each ``eps_t`` is N(0, I), so the
        per-step Gaussian of :meth:`sample` stays the residual's marginal distribution, the
        log-probability PPO uses (as gSDE does with its held exploration matrix). Correlated
        noise adds up over a skill, where independent draws average out under the closed-loop
        decoder's correction.
        """
        fresh = torch.randn_like(like)
        if previous is None or not self.correlated:
            return fresh
        beta = self.noise_correlation
        return beta * previous + (1.0 - beta * beta) ** 0.5 * fresh

    def sample(
        self, state: Tensor, z: Tensor, decoded_action: Tensor, deterministic: bool = False, noise: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """``delta = loc + scale * noise [..., A]`` (the mean when ``deterministic``; ``noise`` a fresh
        N(0, I) draw unless given, see :meth:`next_noise`) and its log-probability ``[...]``, that
        of the ``IndependentNormal`` of :func:`residual_actor` (tested equal).

        Written out rather than built as a distribution: constructing ``IndependentNormal`` per
        inner step took 48 us against 20 us for these lines (8 envs), which cost the skill env
        2-4% of its rate (same-actions ratio 0.80 against 0.82 at 8 envs, 0.49 against 0.52 at 1).
        """
        loc, scale = self.head(state, z, decoded_action)
        if deterministic:
            delta = loc
        else:
            delta = loc + scale * (torch.randn_like(loc) if noise is None else noise)
        log_prob = -(((delta - loc) / scale).pow(2) / 2 + scale.log() + 0.5 * math.log(2 * math.pi)).sum(-1)
        return delta, log_prob

    def act(
        self, state: Tensor, z: Tensor, decoded_action: Tensor, weight: float, deterministic: bool, noise: Tensor | None
    ) -> tuple[Tensor, Tensor, Tensor, Tensor | None]:
        """One inner step of a skill: ``(action, delta, log_prob, noise)``, where ``action =
        clip(a'_t + w * delta_t, -1, 1) [..., A]``, ``delta`` and ``log_prob`` as :meth:`sample`
        gives them, and ``noise`` the step's draw (``None`` when ``deterministic``), to pass back
        as ``noise`` for the next step of the same skill (:meth:`next_noise`)."""
        noise = None if deterministic else self.next_noise(noise, decoded_action)
        delta, log_prob = self.sample(state, z, decoded_action, deterministic, noise)
        return (decoded_action + weight * delta).clamp(-1.0, 1.0), delta, log_prob, noise


def gaussian_actor(module: nn.Module, in_keys: Sequence[str], action_key: str, log_prob_key: str) -> ProbabilisticActor:
    """``in_keys -> action_key ~ IndependentNormal(loc, scale)`` with ``log_prob_key``, where
    ``module(*in_keys)`` returns ``(loc, scale)`` (a :class:`GaussianHead` or a :class:`ResidualPolicy`)."""
    return ProbabilisticActor(
        TensorDictModule(module, in_keys=list(in_keys), out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        out_keys=[action_key],
        distribution_class=IndependentNormal,
        return_log_prob=True,
        log_prob_key=log_prob_key,
    )


def high_level_actor(head: GaussianHead) -> ProbabilisticActor:
    """``state -> g ~ IndependentNormal(loc, scale)`` with ``g_log_prob``: the collector's policy and
    the high-level ``ClipPPOLoss`` actor."""
    return gaussian_actor(head, [keys.STATE], keys.HL_ACTION, keys.HL_ACTION_LOG_PROB)


def residual_actor(residual: ResidualPolicy) -> ProbabilisticActor:
    """``(state, z, decoded_action) -> residual`` with ``residual_log_prob``, for the residual
    ``ClipPPOLoss`` on flattened inner steps."""
    return gaussian_actor(residual, RESIDUAL_IN_KEYS, keys.RESIDUAL, keys.RESIDUAL_LOG_PROB)
