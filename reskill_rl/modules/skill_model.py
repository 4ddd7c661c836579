"""``SkillModel``: the normaliser, skill VAE and skill prior as one module, and its checkpoints.

A checkpoint is ``torch.save({"config": ..., "state_dict": ..., "format_version": 1, **extra})``:
only plain containers, numbers, strings and tensors, so it loads with ``weights_only=True`` and
needs no class paths (the reference pickled whole modules; ``docs/reference_differences.md``
section 8, item 13). The normaliser's statistics are buffers, hence part of ``state_dict``.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from torch import nn

from reskill_rl.files import load_weights_only, save_torch_atomic
from reskill_rl.modules.flows import ConditionalRealNVP, prior_forward_module, prior_inverse_module
from reskill_rl.modules.normalization import StateNormalizer
from reskill_rl.modules.skill_vae import SkillDecoder, SkillEncoder, decoder_module, encoder_module

FORMAT_VERSION = 1
_RESERVED = ("config", "state_dict", "format_version")


class SkillCheckpointError(RuntimeError):
    """A skill checkpoint file that cannot be read or does not hold a skill model."""


class SkillModel(nn.Module):
    """Normaliser + encoder + decoder + prior sharing one :class:`StateNormalizer`.

    Args:
        state_dim: ``S`` (22 block tasks, 43 hook tasks).
        action_dim: ``A`` (4). z_dim: ``Z`` (4). horizon: ``H`` (10), recorded for users.
        lstm_hidden, mlp_hidden, activation, scale_mapping: see :class:`SkillEncoder`
            (``mlp_hidden`` and ``activation`` are shared with the decoder).
        prior_couplings, prior_hidden, prior_separate_nets, prior_log_scale_bound, prior_activation: see
            :class:`ConditionalRealNVP` (``n_couplings``, ``hidden``, ...).

    Attributes: ``normalizer``, ``encoder``, ``decoder``, ``prior``, and ``config`` (the
    constructor arguments, a plain dict: ``SkillModel(**model.config)`` rebuilds the architecture).

    Call ``model.normalizer.fit(states)`` on the training states before training. For RL use
    ``model.eval()`` (BatchNorm running statistics; see :class:`SkillDecoder`).
    """

    def __init__(
        self,
        state_dim: int,
        action_dim: int = 4,
        z_dim: int = 4,
        horizon: int = 10,
        lstm_hidden: int = 128,
        mlp_hidden: Sequence[int] = (64, 32),
        activation: str = "relu",
        scale_mapping: str = "exp",
        prior_couplings: int = 4,
        prior_hidden: Sequence[int] = (128, 128),
        prior_separate_nets: bool = False,
        prior_log_scale_bound: float = 2.0,
        prior_activation: str = "relu",
    ) -> None:
        super().__init__()
        self.config: dict[str, Any] = {
            "state_dim": int(state_dim),
            "action_dim": int(action_dim),
            "z_dim": int(z_dim),
            "horizon": int(horizon),
            "lstm_hidden": int(lstm_hidden),
            "mlp_hidden": [int(h) for h in mlp_hidden],
            "activation": str(activation),
            "scale_mapping": str(scale_mapping),
            "prior_couplings": int(prior_couplings),
            "prior_hidden": [int(h) for h in prior_hidden],
            "prior_separate_nets": bool(prior_separate_nets),
            "prior_log_scale_bound": float(prior_log_scale_bound),
            "prior_activation": str(prior_activation),
        }
        self.state_dim, self.action_dim, self.z_dim, self.horizon = state_dim, action_dim, z_dim, horizon
        self.normalizer = StateNormalizer(state_dim)
        self.encoder = SkillEncoder(
            state_dim, action_dim, z_dim, lstm_hidden, mlp_hidden, activation, scale_mapping, self.normalizer
        )
        self.decoder = SkillDecoder(state_dim, action_dim, z_dim, mlp_hidden, activation, self.normalizer)
        self.prior = ConditionalRealNVP(
            state_dim,
            z_dim,
            prior_couplings,
            prior_hidden,
            prior_separate_nets,
            prior_log_scale_bound,
            prior_activation,
            self.normalizer,
        )

    @classmethod
    def reference(cls, state_dim: int, **overrides: Any) -> SkillModel:
        """The reference code's architecture: LeakyReLU, and a flow of separate scale and shift nets
        of two 512-unit layers with ``tanh`` log-scales (bound 1). States are still normalised."""
        kwargs = dict(
            activation="leaky_relu",
            prior_hidden=(512, 512),
            prior_separate_nets=True,
            prior_log_scale_bound=1.0,
            prior_activation="leaky_relu",
        )
        kwargs.update(overrides)
        return cls(state_dim, **kwargs)

    def vae_parameters(self) -> list[nn.Parameter]:
        """Encoder and decoder parameters (for a separate VAE optimiser)."""
        return [*self.encoder.parameters(), *self.decoder.parameters()]

    def prior_parameters(self) -> list[nn.Parameter]:
        """Prior parameters (for a separate prior optimiser)."""
        return list(self.prior.parameters())

    def encoder_module(self, **keys: Any):
        """:func:`~reskill_rl.modules.skill_vae.encoder_module` of this model (keyword key overrides)."""
        return encoder_module(self.encoder, **keys)

    def decoder_module(self, **keys: Any):
        """:func:`~reskill_rl.modules.skill_vae.decoder_module` of this model (keyword key overrides)."""
        return decoder_module(self.decoder, **keys)

    def prior_inverse_module(self, **keys: Any):
        """:func:`~reskill_rl.modules.flows.prior_inverse_module` of this model's prior: ``(g, state) -> z``
        (keyword key overrides)."""
        return prior_inverse_module(self.prior, **keys)

    def prior_forward_module(self, **keys: Any):
        """:func:`~reskill_rl.modules.flows.prior_forward_module` of this model's prior: ``(z, state) ->
        (g, prior_log_det, prior_log_prob)`` (keyword key overrides)."""
        return prior_forward_module(self.prior, **keys)


def check_state_size(model: SkillModel, state_dim: int, source: str) -> None:
    """Raise ``ValueError`` unless ``model`` takes states of size ``state_dim`` (as ``source`` gives).

    Example: ``check_state_size(model, env.observation_spec["state"].shape[-1], "reskill/ComplexHook-v0")``.
    """
    if int(model.state_dim) != int(state_dim):
        raise ValueError(
            f"skill model takes states of size {model.state_dim}, but {source} gives states of size {state_dim}"
        )


def save_skill_model(path: str | os.PathLike, model: SkillModel, extra: dict[str, Any] | None = None) -> Path:
    """Write ``{"config", "state_dict", "format_version", **extra}`` to ``path`` (atomically); returns the path.

    ``extra`` (e.g. epoch, losses, the dataset's name) must itself be ``weights_only``-loadable:
    tensors, numbers, strings, and lists/dicts of them.
    """
    path = Path(path)
    extra = dict(extra or {})
    clash = [key for key in _RESERVED if key in extra]
    if clash:
        raise ValueError(f"extra may not use the reserved keys {clash}")
    if not bool(model.normalizer.fitted):
        warnings.warn(f"saving a skill model whose state normaliser was never fitted to {path}", stacklevel=2)
    state_dict = {name: tensor.detach().cpu() for name, tensor in model.state_dict().items()}
    payload = {"config": dict(model.config), "state_dict": state_dict, "format_version": FORMAT_VERSION, **extra}
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_torch_atomic(path, payload)


def load_skill_model(
    path: str | os.PathLike, map_location: str | torch.device = "cpu"
) -> tuple[SkillModel, dict[str, Any]]:
    """Read a checkpoint of :func:`save_skill_model` with ``weights_only=True``; the model is in eval mode.

    Returns ``(model, extra)``. Raises ``FileNotFoundError`` for a missing file and
    :class:`SkillCheckpointError` for one that is corrupt, truncated or not a skill checkpoint;
    both messages name the path.
    """
    path = Path(path)
    payload = load_weights_only(path, "skill checkpoint", SkillCheckpointError, map_location)
    if not isinstance(payload, dict) or "config" not in payload or "state_dict" not in payload:
        raise SkillCheckpointError(f"{path} is not a skill checkpoint (no 'config' and 'state_dict' entries)")
    if "kind" in payload:  # behaviour priors share the format and say what they are
        raise SkillCheckpointError(f"{path} holds a {payload['kind']} model, not a skill model")
    version = payload.get("format_version")
    if version != FORMAT_VERSION:
        raise SkillCheckpointError(f"{path} has skill checkpoint format {version!r}; this code reads {FORMAT_VERSION}")
    try:
        model = SkillModel(**payload["config"])
        model.load_state_dict(payload["state_dict"])
    except (TypeError, ValueError, RuntimeError) as err:
        raise SkillCheckpointError(f"skill checkpoint {path} does not match the SkillModel: {err}") from err
    model.to(map_location).eval()
    extra = {key: value for key, value in payload.items() if key not in _RESERVED}
    return model, extra
