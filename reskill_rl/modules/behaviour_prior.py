"""``BehaviourPrior``: a single-step, state-conditioned real NVP over actions (Singh et al.'s PARROT,
the paper's [4]; appendix C's "Behaviour Prior").

It is the skill prior's flow (:class:`~reskill_rl.modules.flows.ConditionalRealNVP`) over the
action instead of the skill latent: ``g = f(a, s)`` with base ``N(0, I_A)``, trained by maximum
likelihood on the demonstrations' (state, executed action) pairs. A policy acting in its base
space chooses ``g`` every env step and executes ``a = f^-1(g, s)``; an untrained one draws
``g ~ N(0, I)``. Shapes: ``S`` state size, ``A`` action size (4), leading batch dims ``...``
matching between actions/``g`` and the raw state. Actions are in the env's units (``[-1, 1]``,
0.05 m per unit for the position entries); the flow's output is not bounded, so callers clip.

Checkpoints use the skill model's format (:func:`~reskill_rl.modules.skill_model.save_skill_model`:
``{"config", "state_dict", "format_version", **extra}``, ``weights_only``-loadable) with
``extra["kind"] == "behaviour_prior"``, so neither loader mistakes one file for the other.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from reskill_rl.files import load_weights_only
from reskill_rl.modules.flows import ConditionalRealNVP
from reskill_rl.modules.normalization import StateNormalizer
from reskill_rl.modules.skill_model import FORMAT_VERSION, SkillCheckpointError, save_skill_model

KIND = "behaviour_prior"
"""``extra["kind"]`` of a behaviour-prior checkpoint."""


class BehaviourPrior(nn.Module):
    """State normaliser + conditional real NVP over one action.

    Args:
        state_dim: ``S`` (22 block tasks, 43 hook tasks).
        action_dim: ``A`` (4): the flow's dimension.
        n_couplings, hidden, log_scale_bound, activation: see :class:`ConditionalRealNVP`
            (the skill prior's defaults: 4 couplings of (128, 128), log-scale bound 2, ReLU).

    Attributes: ``normalizer``, ``flow``, ``state_dim``, ``action_dim`` and ``config`` (the
    constructor arguments: ``BehaviourPrior(**prior.config)`` rebuilds the architecture). Call
    ``prior.normalizer.fit(states)`` on the training states before training.
    """

    def __init__(
        self,
        state_dim: int,
        action_dim: int = 4,
        n_couplings: int = 4,
        hidden: Sequence[int] = (128, 128),
        log_scale_bound: float = 2.0,
        activation: str = "relu",
    ) -> None:
        super().__init__()
        self.config: dict[str, Any] = {
            "state_dim": int(state_dim),
            "action_dim": int(action_dim),
            "n_couplings": int(n_couplings),
            "hidden": [int(h) for h in hidden],
            "log_scale_bound": float(log_scale_bound),
            "activation": str(activation),
        }
        self.state_dim, self.action_dim = int(state_dim), int(action_dim)
        self.normalizer = StateNormalizer(state_dim)
        self.flow = ConditionalRealNVP(
            state_dim, action_dim, n_couplings, hidden, False, log_scale_bound, activation, self.normalizer
        )

    def log_prob(self, actions: Tensor, states: Tensor) -> Tensor:
        """``log p(a | s)`` (nats), ``actions [..., A]``, raw ``states [..., S]`` -> ``[...]``."""
        return self.flow.log_prob(actions, states)

    def action(self, g: Tensor, states: Tensor) -> Tensor:
        """The action ``f^-1(g, s) [..., A]`` of base-space points ``g [..., A]`` in raw ``states [..., S]``."""
        return self.flow.inverse(g, states)

    def sample(self, states: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """One action per state, ``g ~ N(0, I)``: ``states [..., S]`` -> ``[..., A]`` (unclipped)."""
        return self.flow.sample(states, generator)


def save_behaviour_prior(path: str | os.PathLike, prior: BehaviourPrior, extra: dict[str, Any] | None = None) -> Path:
    """Write ``prior`` to ``path`` atomically (the skill checkpoint format, ``kind`` set); returns the path."""
    return save_skill_model(path, prior, {**(extra or {}), "kind": KIND})


def load_behaviour_prior(
    path: str | os.PathLike, map_location: str | torch.device = "cpu"
) -> tuple[BehaviourPrior, dict[str, Any]]:
    """Read a checkpoint of :func:`save_behaviour_prior` (``weights_only=True``); the prior is in eval mode.

    Returns ``(prior, extra)``. Raises ``FileNotFoundError`` for a missing file and
    :class:`~reskill_rl.modules.SkillCheckpointError` for one that is unreadable or not a
    behaviour prior (a skill model's checkpoint included); both messages name the path.
    """
    path = Path(path)
    payload = load_weights_only(path, "behaviour-prior checkpoint", SkillCheckpointError, map_location)
    if not isinstance(payload, dict) or payload.get("kind") != KIND:
        found = payload.get("kind", "a skill model") if isinstance(payload, dict) else type(payload).__name__
        raise SkillCheckpointError(f"{path} is not a behaviour-prior checkpoint (it holds {found})")
    if payload.get("format_version") != FORMAT_VERSION:
        raise SkillCheckpointError(
            f"{path} has checkpoint format {payload.get('format_version')!r}; this code reads {FORMAT_VERSION}"
        )
    try:
        prior = BehaviourPrior(**payload["config"])
        prior.load_state_dict(payload["state_dict"])
    except (KeyError, TypeError, ValueError, RuntimeError) as err:
        raise SkillCheckpointError(f"behaviour-prior checkpoint {path} does not match BehaviourPrior: {err}") from err
    prior.to(map_location).eval()
    extra = {key: value for key, value in payload.items() if key not in ("config", "state_dict", "format_version")}
    return prior, extra
