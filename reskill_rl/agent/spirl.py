"""SPiRL's high-level policy distribution: a squashed Gaussian over skill latents whose
log-probability is the divergence to the frozen skill prior, so that TorchRL's ``SACLoss`` reading
it as a log-probability optimises SPiRL's objective (``recipes/spirl.py``)."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import Tensor
from torchrl.modules import TanhNormal

from reskill_rl import keys


class PriorRatioTanhNormal(TanhNormal):
    """The high-level policy over ``z [..., Z]``: ``z = latent_range * tanh(u)``, ``u ~ N(loc, scale)``
    (TorchRL's ``TanhNormal``; SPiRL squashes its high-level actions the same way,
    ``max_action_range`` 2 against its unit-variance prior). Its log-probability is replaced by the
    divergence to the skill prior, ``D = (log pi(z|s) - log p(z|s)) / Z`` ``[...]``: on a sample of
    ``pi`` it is the one-sample Monte-Carlo estimate of ``KL(pi || p)`` per latent dimension, as
    SPiRL's analytic KL is averaged over them, so TorchRL's ``SACLoss`` reading it as a
    log-probability optimises SPiRL's objective. Sampling, the deterministic action
    (``latent_range * tanh(loc)``) and the reparameterisation are the ``TanhNormal``'s.

    ``D`` is clamped to ``[-max_divergence, max_divergence]``, as SPiRL clamps its divergence, but
    its gradient is that of the unclamped ``D``: SPiRL's ``torch.clamp`` passes no gradient beyond
    the bound, which against a flow is a trap (nothing pulls a policy at the clamp back toward the
    prior while alpha rises without bound; measured in docs/baselines.md, "SPiRL with the total
    KL"). Written by hand (a straight-through clamp) because neither TorchRL nor torch has one.

    Args:
        loc, scale: ``[..., Z]``, of ``u``. state: the raw states ``[..., S]`` the prior is
            conditioned on.
        prior: the skill model's ``prior_forward_module()`` (frozen), which writes ``log p(z|s)``
            (``prior_log_prob``) from ``z`` and ``state``.
        latent_range: the bound on ``|z|`` (the SPiRL recipe's ``latent_range``).
        max_divergence: the clamp's bound (its ``max_divergence``).
    """

    def __init__(
        self,
        loc: Tensor,
        scale: Tensor,
        state: Tensor,
        prior: TensorDictModule,
        latent_range: float = 2.0,
        max_divergence: float = 100.0,
    ) -> None:
        super().__init__(loc, scale, low=-latent_range, high=latent_range)
        self.state, self.prior, self.max_divergence = state, prior, max_divergence

    def divergence(self, z: Tensor, log_pi: Tensor) -> Tensor:
        """``D [...]`` of latents ``z [..., Z]`` whose log-probability under the policy is ``log_pi [...]``."""
        at = TensorDict({keys.SKILL_Z: z, keys.STATE: self.state}, batch_size=[])  # z may lead with sample dims
        ratio = (log_pi - self.prior(at).get(keys.PRIOR_LOG_PROB)) / z.shape[-1]
        clamped = ratio.detach().clamp(-self.max_divergence, self.max_divergence)
        return clamped + (ratio - ratio.detach())  # exactly the clamped value; the ratio's gradient

    def log_prob(self, value: Tensor) -> Tensor:
        return self.divergence(value, super().log_prob(value))

    def rsample_and_log_prob(self, sample_shape: torch.Size | tuple[int, ...] = ()) -> tuple[Tensor, Tensor]:
        """A reparameterised sample and its ``D``, scored on the pre-tanh draw itself (``SACLoss``'s path)."""
        z, log_pi = super().rsample_and_log_prob(sample_shape)
        return z, self.divergence(z, log_pi)
