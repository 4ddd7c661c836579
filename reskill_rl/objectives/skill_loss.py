"""The joint skill loss (appendix Eq. 1-3): VAE embedding loss plus the flow prior's NLL on detached z."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs.utils import ExplorationType
from torchrl.objectives import LossModule

from reskill_rl.modules.skill_model import SkillModel
from reskill_rl.modules.skill_vae import ACTIONS, DECODED_ACTIONS, STATES, Z_LOC, Z_SCALE, Z

DEFAULT_BETA = 1e-3
"""Default KL weight, on a KL summed over latent dims and averaged over windows, against a
reconstruction MSE averaged over every action entry.

Chosen by measurement (default architecture, batch 128, Adam 1e-3, held-out windows; "real-ish":
37k windows of a scripted push/grasp controller with smooth noise on FetchBlockSkills;
"synthetic": :func:`reskill_rl.bench.skills_fit.synthetic_windows`). "Coverage" is the mean over windows
of the best of 8 prior samples ``z = f^-1(g ~ N(0, I), s_0)``, decoded on the window's states,
MSE to the true actions; "precision" (synthetic only) the MSE of a decoded prior sample to the
nearest valid skill. 12k steps (reference-equivalent beta = 1e-8 summed = 1.28e-6 here):

=========  ==============  ==============  ===============  ===============  =================
beta       real rec MSE    real coverage   synth rec MSE    synth coverage   synth precision
=========  ==============  ==============  ===============  ===============  =================
1.28e-6    0.0298          0.0445          0.00296          0.0609           0.0248
3e-4       0.0301          0.0414          0.00285          0.0584           0.0271
1e-3       0.0328          0.0383          0.00306          0.0504           0.0257
=========  ==============  ==============  ===============  ===============  =================

At 4k steps 3e-3 and 1e-2 cost 25-40% (real) and 20-120% (synthetic) reconstruction, and from
1e-2 the real-ish posterior collapses (encoded means' std 0.1, 0.007 at 3e-2). 1e-3 gives the
prior samples that decode closest to real skills on both datasets (-14%, -17% vs the reference's
beta) at a 3-10% reconstruction cost, and a latent of about unit scale (N(0, I) samples decode
sensibly even without the flow, where the reference's latent has std ~2-3 and posterior std
0.01). Caveat: at 1e-3 on the real-ish data the flow adds no coverage over N(0, I) (at 3e-4 it
does); pass ``beta=3e-4`` to favour reconstruction, or ``beta=1e-8, kl_reduction="sum"`` for the
reference's choice."""


class SkillPriorLoss(LossModule):
    """``L_skills = L_embed + L_prior`` for a :class:`~reskill_rl.modules.SkillModel`.

    Reads a batch ``[B]`` of skill windows (``states [B, H, S]``, ``actions [B, H, A]``), runs the
    encoder (a reparameterised sample ``z``) and the decoder (closed loop on the window's states),
    and returns a TensorDict of scalars:

    - ``loss_reconstruction``: mean squared error between decoded and true actions, averaged over
      ``B, H, A`` (the appendix's MSE form of ``log p(a_t | z, s_t)``);
    - ``loss_kl``: ``beta * KL(q(z | s, a) || N(0, I))``, the KL summed over latent dims and
      averaged over windows (``kl_reduction="mean"``); ``kl_reduction="sum"`` sums it over the
      batch too, as the reference does (its ``beta = 1e-8`` then equals ``beta = 1.28e-6`` here at
      batch 128);
    - ``loss_prior``: ``prior_weight * -log p(z | s_0)`` under the flow, averaged over windows,
      computed on ``z.detach()``: no gradient of it reaches the encoder or decoder (Eq. 2-3), and
      the VAE terms never touch the prior;
    - diagnostics (detached, unweighted): ``kl`` (nats per window), ``prior_nll`` (nats per
      window), ``posterior_scale`` (mean ``sigma_z``).

    The sum of the ``loss_*`` entries is the objective; one optimiser over all parameters, or one
    for the VAE and one for the prior, give the same gradients.

    Args:
        skill_model: the model to train.
        beta: KL weight (default :data:`DEFAULT_BETA`).
        kl_reduction: ``"mean"`` (default) or ``"sum"`` over the batch (see above).
        prior_weight: weight of the prior NLL (1, Eq. 3).
        clip_target_actions: clip true actions to ``[-1, 1]`` before the MSE (default ``True``):
            the env clips what it executes, and the tanh decoder cannot reach beyond (the reference
            trained on unclipped targets, ``docs/reference_differences.md`` section 8 item 4).

    Keys (``set_keys``): ``states``, ``actions`` (read); ``z_loc``, ``z_scale``, ``z``,
    ``decoded_actions`` (written into a shallow copy of the input, not the input itself).

    The posterior is sampled (``ExplorationType.RANDOM``) even though TorchRL losses otherwise run
    deterministic: the ELBO needs a sample.
    """

    @dataclass
    class _AcceptedKeys:
        states: str = STATES
        actions: str = ACTIONS
        z_loc: str = Z_LOC
        z_scale: str = Z_SCALE
        z: str = Z
        decoded_actions: str = DECODED_ACTIONS

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    deterministic_sampling_mode = ExplorationType.RANDOM

    def __init__(
        self,
        skill_model: SkillModel,
        *,
        beta: float = DEFAULT_BETA,
        kl_reduction: str = "mean",
        prior_weight: float = 1.0,
        clip_target_actions: bool = True,
    ) -> None:
        super().__init__()
        if kl_reduction not in ("mean", "sum"):
            raise ValueError(f"kl_reduction must be 'mean' or 'sum', got {kl_reduction!r}")
        if beta < 0 or prior_weight < 0:
            raise ValueError(f"beta and prior_weight must be >= 0, got {beta} and {prior_weight}")
        self.skill_model = skill_model
        self.beta = float(beta)
        self.kl_reduction = kl_reduction
        self.prior_weight = float(prior_weight)
        self.clip_target_actions = clip_target_actions
        self._build_td_modules()

    def _build_td_modules(self) -> None:
        keys = self.tensor_keys
        # Held outside nn.Module registration: the weights already live in self.skill_model.
        self.__dict__["_encoder_td"] = self.skill_model.encoder_module(
            states_key=keys.states, actions_key=keys.actions, loc_key=keys.z_loc, scale_key=keys.z_scale, z_key=keys.z
        )
        self.__dict__["_decoder_td"] = self.skill_model.decoder_module(
            z_key=keys.z, states_key=keys.states, out_key=keys.decoded_actions
        )

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        self._build_td_modules()  # no value estimator: rebuild the modules on the new keys

    @property
    def in_keys(self) -> list[str]:
        return [self.tensor_keys.states, self.tensor_keys.actions]

    @property
    def out_keys(self) -> list[str]:
        return ["loss_reconstruction", "loss_kl", "loss_prior", "kl", "prior_nll", "posterior_scale"]

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        keys = self.tensor_keys
        td = tensordict.copy()
        self._encoder_td(td)
        self._decoder_td(td)
        actions = td.get(keys.actions)
        if self.clip_target_actions:
            actions = actions.clamp(-1.0, 1.0)
        loss_reconstruction = torch.nn.functional.mse_loss(td.get(keys.decoded_actions), actions)

        loc, scale = td.get(keys.z_loc), td.get(keys.z_scale)
        kl_per_window = 0.5 * (loc.pow(2) + scale.pow(2) - 1.0 - 2.0 * scale.log()).sum(-1)
        kl = kl_per_window.mean()
        loss_kl = self.beta * (kl if self.kl_reduction == "mean" else kl_per_window.sum())

        first_states = td.get(keys.states)[..., 0, :]
        prior_nll = -self.skill_model.prior.log_prob(td.get(keys.z).detach(), first_states).mean()
        return TensorDict(
            {
                "loss_reconstruction": loss_reconstruction,
                "loss_kl": loss_kl,
                "loss_prior": self.prior_weight * prior_nll,
                "kl": kl.detach(),
                "prior_nll": prior_nll.detach(),
                "posterior_scale": scale.detach().mean(),
            },
            batch_size=[],
        )
