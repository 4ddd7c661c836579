"""The agent's policies and critics: small MLPs over normalised states.

Both levels follow the SpinningUp PPO the paper uses: separate actor and critic MLPs, and a
Gaussian policy whose standard deviation is a learned, state-independent parameter (clamped to
``std_range``, as in the reference). TorchRL's ``AddStateIndependentNormalScale`` has only a lower
bound, hence :class:`GaussianHead`. States pass through the skill model's frozen
:class:`~reskill_rl.modules.StateNormalizer` (fitted on the demonstrations), so raw positions in
metres and velocities in m/step reach the MLPs on one scale.

Shapes: ``state [..., S]``, ``z [..., Z]``, ``decoded_action [..., A]``, ``g [..., Z]``.

The residual's step (its noise, its Gaussian draw and log-density, the gated action) is written
once, in :func:`ar1_noise`, :func:`gaussian_step` and :func:`gated_action`, over torch tensors and
numpy arrays alike: :meth:`ResidualPolicy.act` runs them on tensors, its
:meth:`~ResidualPolicy.numpy_kernel` (the skill env's inner step) on numpy arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from tensordict.nn import TensorDictModule
from torch import Tensor, nn
from torchrl.modules import MLP, IndependentNormal, ProbabilisticActor

from reskill_rl import keys
from reskill_rl.agent.gate import ResidualGate
from reskill_rl.modules import NumpyNormalizer, StateNormalizer
from reskill_rl.modules.numpy_kernels import Layer, mlp_layers, run_layers

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}
RESIDUAL_IN_KEYS = [keys.STATE, keys.SKILL_Z, keys.DECODED_ACTION]
"""What the residual policy and its critic read: ``(s_t, z, a'_t)`` (appendix B)."""

HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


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

    def numpy_kernel(self) -> NumpyStateMLP:
        """:meth:`forward` on float32 numpy arrays ``[N, ...]``, over views of the parameters (in-place
        updates show; the normaliser's statistics are copied now). :mod:`reskill_rl.modules.numpy_kernels`
        says why numpy."""
        return NumpyStateMLP(self.normalizer.numpy_kernel(), mlp_layers(self.net))


class NumpyStateMLP:
    """:meth:`StateMLP.numpy_kernel`: ``(state [N, S], *extras) -> MLP(concat(norm(state), *extras))``."""

    __slots__ = ("normalize", "layers")

    def __init__(self, normalize: NumpyNormalizer, layers: list[Layer]) -> None:
        self.normalize, self.layers = normalize, layers

    def __call__(self, state: np.ndarray, *extras: np.ndarray) -> np.ndarray:
        return run_layers(self.layers, np.concatenate([self.normalize(state), *extras], axis=-1))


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
        return loc, self.scale().expand_as(loc)

    def scale(self) -> Tensor:
        """The standard deviation ``[A]``: ``exp(log_std)`` clamped to ``std_range``."""
        return self.log_std.clamp(*self.log_std_range).exp()

    def numpy_kernel(self) -> NumpyGaussianHead:
        """:meth:`forward` on float32 numpy arrays: the mean's :meth:`StateMLP.numpy_kernel` and the
        scale as it is now."""
        scale = self.scale().detach().numpy()
        return NumpyGaussianHead(self.mean.numpy_kernel(), scale, np.log(scale))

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


class NumpyGaussianHead:
    """:meth:`GaussianHead.numpy_kernel`: ``mean`` (a :class:`NumpyStateMLP`), ``scale`` and
    ``log_scale`` (float32 ``[A]``); ``__call__(state, *extras) -> (loc [N, A], scale [A])``."""

    __slots__ = ("mean", "scale", "log_scale")

    def __init__(self, mean: NumpyStateMLP, scale: np.ndarray, log_scale: np.ndarray) -> None:
        self.mean, self.scale, self.log_scale = mean, scale, log_scale

    def __call__(self, state: np.ndarray, *extras: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.mean(state, *extras), self.scale


def project_log_stds_(module: nn.Module) -> None:
    """:meth:`GaussianHead.project_log_std_` for every :class:`GaussianHead` in ``module``."""
    for head in module.modules():
        if isinstance(head, GaussianHead):
            head.project_log_std_()


# -- the residual's step: one definition, on torch tensors or numpy arrays ---------------------------
def ar1_noise(previous: Any, fresh: Any, beta: Any) -> Any:
    """The standard-normal noise ``eps_t [..., A]`` of an inner step from ``fresh``, a new N(0, I)
    draw ``xi_t``: ``xi_t`` itself when ``previous`` is ``None`` (a skill's first step, or noise
    that is not correlated), else ``beta * eps_{t-1} + sqrt(1 - beta^2) * xi_t``. ``beta``: a number,
    or ``[A]`` of ``previous``'s kind (tensor or array)."""
    if previous is None:
        return fresh
    return beta * previous + (1.0 - beta * beta) ** 0.5 * fresh


def gaussian_step(loc: Any, scale: Any, log_scale: Any, noise: Any) -> tuple[Any, Any]:
    """``(delta, log_prob)``: ``delta = loc + scale * noise [..., A]`` (``loc``, the mode, when
    ``noise`` is ``None``) and its log-density under ``N(loc, scale)`` summed over the last
    dimension ``[...]``; ``log_scale = log(scale)``. ``scale``/``log_scale`` broadcast against ``loc``."""
    delta = loc if noise is None else loc + scale * noise
    standard = (delta - loc) / scale
    return delta, -(standard * standard / 2 + log_scale + HALF_LOG_2PI).sum(-1)


def gated_action(decoded_action: Any, weight: float, delta: Any) -> Any:
    """The executed action ``clip(a'_t + w * delta_t, -1, 1) [..., A]`` (Eq. 4)."""
    return (decoded_action + weight * delta).clip(-1.0, 1.0)


class ResidualPolicy(nn.Module):
    """The low-level policy ``pi_LL(delta | s_t, z, a'_t)`` and the gate ``w`` that scales it.

    Its distribution is :attr:`distribution_class` over ``(loc, scale)`` of :meth:`forward`, with
    the noise of :meth:`next_noise`. :meth:`act` takes one inner step on tensors (the path of
    :class:`~reskill_rl.agent.skill_transform.SkillTransform`, no TensorDict), :meth:`numpy_kernel`
    the same step on numpy arrays (``SkillEnv``'s), both through :func:`ar1_noise`,
    :func:`gaussian_step` and :func:`gated_action`; :func:`residual_actor` wraps :meth:`forward`
    in that distribution for TorchRL's ``ClipPPOLoss``.

    Args:
        noise_correlation: ``beta`` in ``[0, 1]``, the correlation of the exploration noise between
            consecutive inner steps of a skill (:meth:`next_noise`): one number for every action
            dimension, or one per dimension (e.g. ``[0, 0, 0, 1]``: the gripper's draw held for the
            skill, the position deltas' fresh each step). 0, the paper's, draws it afresh every
            step; 1 holds one draw for the whole skill.
    """

    distribution_class = IndependentNormal
    """``delta ~ IndependentNormal(loc, scale)``: what :func:`residual_actor` scores with;
    :func:`gaussian_step` writes out its sample and log-density (equal to float32 rounding)."""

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

        An AR(1) process over a skill's steps (:func:`ar1_noise`): ``eps_0 ~ N(0, I)`` (``previous``
        is ``None``), ``eps_t = beta * eps_{t-1} + sqrt(1 - beta^2) * xi_t``. Each ``eps_t`` is
        N(0, I), so the per-step Gaussian of :meth:`sample` stays the residual's marginal
        distribution, the log-probability PPO uses (as gSDE does with its held exploration
        matrix). Correlated noise adds up over a skill, where independent draws average out under
        the closed-loop decoder's correction.
        """
        return ar1_noise(previous if self.correlated else None, torch.randn_like(like), self.noise_correlation)

    def sample(
        self, state: Tensor, z: Tensor, decoded_action: Tensor, deterministic: bool = False, noise: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """``delta = loc + scale * noise [..., A]`` (the mean when ``deterministic``; ``noise`` a fresh
        N(0, I) draw unless given, see :meth:`next_noise`) and its log-probability ``[...]``, that
        of :attr:`distribution_class` (tested equal).

        Written out (:func:`gaussian_step`) rather than built as a distribution: constructing
        ``IndependentNormal`` per inner step took 48 us against 20 us for these lines (8 envs),
        which cost the skill env 2-4% of its rate (same-actions ratio 0.80 against 0.82 at 8
        envs, 0.49 against 0.52 at 1).
        """
        loc, scale = self.head(state, z, decoded_action)
        if not deterministic and noise is None:
            noise = torch.randn_like(loc)
        return gaussian_step(loc, scale, scale.log(), None if deterministic else noise)

    def act(
        self, state: Tensor, z: Tensor, decoded_action: Tensor, weight: float, deterministic: bool, noise: Tensor | None
    ) -> tuple[Tensor, Tensor, Tensor, Tensor | None]:
        """One inner step of a skill: ``(action, delta, log_prob, noise)``, where ``action =
        clip(a'_t + w * delta_t, -1, 1) [..., A]``, ``delta`` and ``log_prob`` as :meth:`sample`
        gives them, and ``noise`` the step's draw (``None`` when ``deterministic``), to pass back
        as ``noise`` for the next step of the same skill (:meth:`next_noise`)."""
        noise = None if deterministic else self.next_noise(noise, decoded_action)
        delta, log_prob = self.sample(state, z, decoded_action, deterministic, noise)
        return gated_action(decoded_action, weight, delta), delta, log_prob, noise

    def numpy_kernel(self) -> NumpyResidual:
        """:meth:`act` on float32 numpy arrays, over views of the parameters as they are now (the
        mean's weights follow in-place updates; the scale and the normaliser's statistics are
        copied): build one per skill. :mod:`reskill_rl.modules.numpy_kernels` says why numpy."""
        beta = self.noise_correlation
        return NumpyResidual(
            self.head.numpy_kernel(), beta.numpy() if isinstance(beta, Tensor) else beta, self.correlated
        )


class NumpyResidual:
    """:meth:`ResidualPolicy.numpy_kernel`: the residual's inner step on numpy arrays."""

    __slots__ = ("head", "beta", "correlated")

    def __init__(self, head: NumpyGaussianHead, beta: float | np.ndarray, correlated: bool) -> None:
        self.head, self.beta, self.correlated = head, beta, correlated

    def act(
        self,
        state: np.ndarray,
        z: np.ndarray,
        decoded: np.ndarray,
        weight: float,
        deterministic: bool,
        noise: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """``(action [N, A], delta [N, A], log_prob [N], noise [N, A] or None)`` as
        :meth:`ResidualPolicy.act` gives them for ``state [N, S]``, ``z [N, Z]``, ``decoded [N, A]``;
        the fresh noise is a ``torch.randn`` draw, so the torch RNG stream is the same as there."""
        head = self.head
        loc = head.mean(state, z, decoded)
        if not deterministic:
            noise = ar1_noise(noise if self.correlated else None, torch.randn(decoded.shape).numpy(), self.beta)
        else:
            noise = None
        delta, log_prob = gaussian_step(loc, head.scale, head.log_scale, noise)
        return gated_action(decoded, weight, delta), delta, log_prob, noise


def gaussian_actor(
    module: nn.Module,
    in_keys: Sequence[str],
    action_key: str,
    log_prob_key: str,
    distribution_class: type = IndependentNormal,
) -> ProbabilisticActor:
    """``in_keys -> action_key ~ distribution_class(loc, scale)`` with ``log_prob_key``, where
    ``module(*in_keys)`` returns ``(loc, scale)`` (a :class:`GaussianHead` or a :class:`ResidualPolicy`)."""
    return ProbabilisticActor(
        TensorDictModule(module, in_keys=list(in_keys), out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        out_keys=[action_key],
        distribution_class=distribution_class,
        return_log_prob=True,
        log_prob_key=log_prob_key,
    )


def high_level_actor(head: GaussianHead) -> ProbabilisticActor:
    """``state -> g ~ IndependentNormal(loc, scale)`` with ``g_log_prob``: the collector's policy and
    the high-level ``ClipPPOLoss`` actor."""
    return gaussian_actor(head, [keys.STATE], keys.HL_ACTION, keys.HL_ACTION_LOG_PROB)


def residual_actor(residual: ResidualPolicy) -> ProbabilisticActor:
    """``(state, z, decoded_action) -> residual`` with ``residual_log_prob``, for the residual
    ``ClipPPOLoss`` on flattened inner steps, in the residual's :attr:`~ResidualPolicy.distribution_class`."""
    return gaussian_actor(
        residual, RESIDUAL_IN_KEYS, keys.RESIDUAL, keys.RESIDUAL_LOG_PROB, residual.distribution_class
    )
