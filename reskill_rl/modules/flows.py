"""The state-conditioned skill prior: a conditional real NVP ``f: Z x S -> G`` (appendix A.0.1, Eq. 2).

``g = f(z, s_0)`` maps a skill latent to the base space, where ``p_G = N(0, I)``; the high-level
policy acts in ``G`` and the skill env runs ``z = f^-1(g, s_0)``. Shapes: ``Z`` latent size (4),
``S`` state size; leading batch dims ``...`` must match between ``z``/``g`` and the (raw) state.

Each affine coupling keeps one half of the latent (``x_in``) and transforms the other
(``x_out``), conditioned on ``x_in`` and the normalised state; consecutive couplings swap the
halves (alternating masks: dims ``[:Z//2]`` condition ``[Z//2:]``, then the reverse)::

    forward:  y_out = x_out * exp(l) + t        log|det| += sum(l)
    inverse:  x_out = (y_out - t) * exp(-l)     with (l, t) = net(x_in, norm(s))

The log-scale is bounded, ``l = b * tanh(u)`` with ``u`` the net's output and ``b =
log_scale_bound``, so every layer scales by at most ``e^b`` either way and the inverse stays
finite. The reference's sigma-net ends in ``tanh``, which is ``b = 1``.

Speed: a coupling net over ``concat(x_in, s)`` has a first layer ``W_x x_in + W_s s + bias``; the
``W_s s + bias`` parts of *all* couplings do not depend on ``z``, so they are computed in one
matrix product before the chain (mathematically the same network; one call instead of four).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule
from torch import Tensor, nn

from reskill_rl import keys
from reskill_rl.modules.normalization import StateNormalizer
from reskill_rl.modules.skill_vae import activation_class

_LOG_2PI = math.log(2 * math.pi)


def _activation_fn(name: str):
    activation_class(name)  # validates the name
    if name == "relu":
        return torch.relu
    return lambda x: torch.nn.functional.leaky_relu(x, 0.01)


class _CouplingNet(nn.Module):
    """One MLP ``(x_in, conditioning) -> out_dim``; its first layer's state part lives in the flow.

    Written functionally (``addmm``/``F.linear`` on the stored parameters, no sub-module calls):
    at batch 1 the flow is bound by per-call overhead, not arithmetic. ``first_weight`` is the first
    layer's ``x_in`` weight stored transposed, ``[in_dim, hidden[0]]``, for a single ``addmm``.
    """

    def __init__(self, in_dim: int, hidden: Sequence[int], out_dim: int, activation: str) -> None:
        super().__init__()
        self._act = _activation_fn(activation)
        self.first_weight = nn.Parameter(torch.empty(in_dim, hidden[0]))  # set by the flow
        self.hidden = nn.ModuleList(nn.Linear(width, size) for width, size in zip(hidden[:-1], hidden[1:], strict=True))
        self.out = nn.Linear(hidden[-1], out_dim)

    def forward(self, x_in: Tensor, cond_term: Tensor) -> Tensor:
        """``x_in [N, in_dim]``, ``cond_term [N, hidden[0]]`` (state part + bias) -> ``[N, out_dim]``."""
        act, linear = self._act, nn.functional.linear
        h = act(torch.addmm(cond_term, x_in, self.first_weight))
        for layer in self.hidden:
            h = act(linear(h, layer.weight, layer.bias))
        return linear(h, self.out.weight, self.out.bias)


class ConditionalRealNVP(nn.Module):
    """Conditional real NVP over a ``z_dim`` latent, conditioned on a raw state (normalised inside).

    Args:
        state_dim: ``S`` of the conditioning state (the window's first state ``s_0``).
        z_dim: ``Z`` (4).
        n_couplings: affine coupling layers (4, alternating halves).
        hidden: hidden sizes of each coupling net. Default (128, 128), chosen by measurement at
            beta 1e-3: held-out prior NLL was the same within noise (0.1-0.2 nats) for (64, 64),
            (128, 128), (256, 256) and the reference's separate (512, 512) nets, on real-ish and
            synthetic windows, and 0.7 nats worse for one layer (128,); 128 costs ~10% throughput
            over 64 and had the best synthetic NLL. Training is ~2.9x faster than with the
            reference's flow (``benchmarks/skills_fit.py``).
        separate_nets: ``False`` (default): one net per coupling outputs both log-scale and
            shift; ``True``: separate scale and shift nets, as in the reference (twice the cost).
        log_scale_bound: ``b`` in ``l = b * tanh(u)`` (default 2.0; the reference's is 1).
        activation: ``"relu"`` or ``"leaky_relu"`` (the reference's).
        normalizer: the shared state normaliser; a fresh identity one if ``None``.

    The output layers start at zero, so a new flow is the identity (``g = z``, ``log_det = 0``).
    Base distribution ``N(0, I_Z)``.
    """

    def __init__(
        self,
        state_dim: int,
        z_dim: int = 4,
        n_couplings: int = 4,
        hidden: Sequence[int] = (128, 128),
        separate_nets: bool = False,
        log_scale_bound: float = 2.0,
        activation: str = "relu",
        normalizer: StateNormalizer | None = None,
    ) -> None:
        super().__init__()
        if z_dim < 2:
            raise ValueError(f"a coupling flow needs z_dim >= 2, got {z_dim}")
        if log_scale_bound <= 0:
            raise ValueError(f"log_scale_bound must be positive, got {log_scale_bound}")
        hidden = tuple(int(h) for h in hidden)
        self.state_dim, self.z_dim, self.n_couplings = state_dim, z_dim, n_couplings
        self.split = z_dim // 2
        self.separate_nets = separate_nets
        self.log_scale_bound = float(log_scale_bound)
        self.normalizer = normalizer if normalizer is not None else StateNormalizer(state_dim)
        n_nets = 2 if separate_nets else 1
        self._width = hidden[0]
        self.cond_proj = nn.Linear(state_dim, n_couplings * n_nets * hidden[0])
        self.nets = nn.ModuleList()
        for i in range(n_couplings):
            in_dim, out_dim = self._dims(i)
            if separate_nets:
                self.nets.append(nn.ModuleList(_CouplingNet(in_dim, hidden, out_dim, activation) for _ in range(2)))
            else:
                self.nets.append(_CouplingNet(in_dim, hidden, 2 * out_dim, activation))
        self._init_first_layers()
        for net in self._coupling_nets():
            nn.init.zeros_(net.out.weight)
            nn.init.zeros_(net.out.bias)

    def _coupling_nets(self) -> list[_CouplingNet]:
        """All coupling nets in ``cond_proj`` order (coupling by coupling; scale net before shift net)."""
        return [net for net in self.nets.modules() if isinstance(net, _CouplingNet)]

    @torch.no_grad()
    def _init_first_layers(self) -> None:
        """Initialise each net's first layer as one ``nn.Linear`` over ``concat(x_in, s)`` would be."""
        width = self._width
        for k, net in enumerate(self._coupling_nets()):
            in_dim = net.first_weight.shape[0]
            full = nn.Linear(in_dim + self.state_dim, width)
            net.first_weight.copy_(full.weight[:, :in_dim].t())
            self.cond_proj.weight[k * width : (k + 1) * width].copy_(full.weight[:, in_dim:])
            self.cond_proj.bias[k * width : (k + 1) * width].copy_(full.bias)

    def _dims(self, i: int) -> tuple[int, int]:
        """(conditioning half size, transformed half size) of coupling ``i``."""
        a, b = self.split, self.z_dim - self.split
        return (a, b) if i % 2 == 0 else (b, a)

    def _flatten(self, x: Tensor, states: Tensor) -> tuple[Tensor, Tensor, torch.Size]:
        lead = x.shape[:-1]
        if states.shape[:-1] != lead:
            states = states.expand(*lead, states.shape[-1])
        return x.reshape(-1, self.z_dim), states.reshape(-1, self.state_dim), lead

    def _cond_terms(self, states: Tensor) -> tuple[Tensor, ...]:
        return self.cond_proj(self.normalizer(states)).split(self._width, dim=-1)

    def _net(self, i: int, x_in: Tensor, cond: tuple[Tensor, ...]) -> tuple[Tensor, Tensor]:
        """Coupling ``i``'s raw outputs ``(u, t)``, each ``[N, out_dim]``; the log-scale is ``b * tanh(u)``."""
        if self.separate_nets:
            scale_net, shift_net = self.nets[i]
            return scale_net.forward(x_in, cond[2 * i]), shift_net.forward(x_in, cond[2 * i + 1])
        return self.nets[i].forward(x_in, cond[i]).chunk(2, dim=-1)

    def forward(self, z: Tensor, states: Tensor) -> tuple[Tensor, Tensor]:
        """``z [..., Z]``, raw ``states [..., S]`` -> ``(g [..., Z], log|det dg/dz| [...])``."""
        flat, states, lead = self._flatten(z, states)
        cond = self._cond_terms(states)
        halves = [flat[:, : self.split], flat[:, self.split :]]
        log_det = flat.new_zeros(flat.shape[0])
        for i in range(self.n_couplings):
            keep = i % 2
            raw, shift = self._net(i, halves[keep], cond)
            log_scale = torch.tanh(raw) * self.log_scale_bound
            halves[1 - keep] = halves[1 - keep] * torch.exp(log_scale) + shift
            log_det = log_det + log_scale.sum(-1)
        return torch.cat(halves, dim=-1).reshape(*lead, self.z_dim), log_det.reshape(lead)

    def inverse(self, g: Tensor, states: Tensor) -> Tensor:
        """``g [..., Z]``, raw ``states [..., S]`` -> ``z = f^-1(g, s) [..., Z]``.

        At batch 1 this is overhead-bound (about 70 tensor ops); call it under
        ``torch.inference_mode()`` / ``no_grad`` or with the prior's parameters frozen.
        """
        flat, states, lead = self._flatten(g, states)
        cond = self._cond_terms(states)
        halves = [flat[:, : self.split], flat[:, self.split :]]
        neg_bound = -self.log_scale_bound
        for i in reversed(range(self.n_couplings)):
            keep = i % 2
            raw, shift = self._net(i, halves[keep], cond)
            halves[1 - keep] = (halves[1 - keep] - shift) * torch.exp(torch.tanh(raw) * neg_bound)
        return torch.cat(halves, dim=-1).reshape(*lead, self.z_dim)

    def log_prob(self, z: Tensor, states: Tensor) -> Tensor:
        """``log p(z | s) = log N(f(z, s); 0, I) + log|det df/dz|``, shape ``[...]`` (nats)."""
        return self.log_prob_from(*self(z, states))

    def log_prob_from(self, g: Tensor, log_det: Tensor) -> Tensor:
        """``log p(z | s)`` ``[...]`` from the forward pass's ``(g [..., Z], log_det [...])``."""
        return -0.5 * (g.pow(2).sum(-1) + self.z_dim * _LOG_2PI) + log_det

    def sample(self, states: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """One prior skill ``z = f^-1(g, s)``, ``g ~ N(0, I)``, per state ``[..., S]`` -> ``[..., Z]``."""
        g = torch.randn(*states.shape[:-1], self.z_dim, generator=generator, dtype=states.dtype, device=states.device)
        return self.inverse(g, states)


class PriorInverse(nn.Module):
    """``(g [..., Z], s [..., S]) -> z = f^-1(g, s) [..., Z]``: the flow's inverse as a module
    (:func:`prior_inverse_module` wraps it in a ``TensorDictModule``)."""

    def __init__(self, flow: ConditionalRealNVP) -> None:
        super().__init__()
        self.flow = flow

    def forward(self, g: Tensor, states: Tensor) -> Tensor:
        return self.flow.inverse(g, states)


class PriorForward(nn.Module):
    """``(z [..., Z], s [..., S]) -> (g [..., Z], log|det dg/dz| [...], log p(z | s) [...])``: the
    flow's forward pass and the latent's log-density, as a module (:func:`prior_forward_module`)."""

    def __init__(self, flow: ConditionalRealNVP) -> None:
        super().__init__()
        self.flow = flow

    def forward(self, z: Tensor, states: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        g, log_det = self.flow(z, states)
        return g, log_det, self.flow.log_prob_from(g, log_det)


def prior_inverse_module(
    flow: ConditionalRealNVP, *, g_key=keys.HL_ACTION, state_key=keys.STATE, z_key=keys.SKILL_Z
) -> TensorDictModule:
    """The prior's inverse as a TensorDictModule: reads ``g`` and the raw state ``s``, writes the
    skill ``z = f^-1(g, s)`` (what a skill env runs for the high-level action ``g``)."""
    return TensorDictModule(PriorInverse(flow), in_keys=[g_key, state_key], out_keys=[z_key])


def prior_forward_module(
    flow: ConditionalRealNVP,
    *,
    z_key=keys.SKILL_Z,
    state_key=keys.STATE,
    g_key=keys.HL_ACTION,
    log_det_key=keys.PRIOR_LOG_DET,
    log_prob_key=keys.PRIOR_LOG_PROB,
) -> TensorDictModule:
    """The prior's forward pass as a TensorDictModule: reads ``z`` and the raw state ``s``, writes
    ``g = f(z, s)``, ``log|det dg/dz|`` and ``log p(z | s)`` (the density a divergence to the prior
    needs)."""
    return TensorDictModule(PriorForward(flow), in_keys=[z_key, state_key], out_keys=[g_key, log_det_key, log_prob_key])
