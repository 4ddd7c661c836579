"""The behaviour prior's loss: the negative log-likelihood of the demonstrations' actions (PARROT)."""

from __future__ import annotations

from dataclasses import dataclass

from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import LossModule

from reskill_rl.modules.behaviour_prior import BehaviourPrior
from reskill_rl.modules.skill_vae import ACTIONS, STATES


class BehaviourPriorLoss(LossModule):
    """``-log p(a_t | s_t)`` under a :class:`~reskill_rl.modules.behaviour_prior.BehaviourPrior`.

    Reads a batch ``[B]`` of windows (``states [B, T, S]``, executed ``actions [B, T, A]``; the
    training loop uses ``T = 1``, single steps) and returns a TensorDict of scalars:
    ``loss_prior`` (the NLL averaged over every step, nats per action) and its detached copy
    ``prior_nll``, named as :class:`~reskill_rl.objectives.skill_loss.SkillPriorLoss` names its
    prior's, so one training loop and one validation report serve both.

    Keys (``set_keys``): ``states``, ``actions`` (read).
    """

    @dataclass
    class _AcceptedKeys:
        states: str = STATES
        actions: str = ACTIONS

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(self, behaviour_prior: BehaviourPrior) -> None:
        super().__init__()
        self.behaviour_prior = behaviour_prior

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass  # no value estimator; the keys are read at call time

    @property
    def in_keys(self) -> list[str]:
        return [self.tensor_keys.states, self.tensor_keys.actions]

    @property
    def out_keys(self) -> list[str]:
        return ["loss_prior", "prior_nll"]

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        states, actions = tensordict.get(self.tensor_keys.states), tensordict.get(self.tensor_keys.actions)
        nll = -self.behaviour_prior.log_prob(actions, states).mean()
        return TensorDict({"loss_prior": nll, "prior_nll": nll.detach()}, batch_size=[])
