"""Behaviour-prior RL (PARROT, Singh et al.): flat PPO acting every env step in the base space of the
single-step behaviour prior (the exploration study's, shipped as ``behaviour_block``) (Figure 5).

    python recipes/behaviour_prior.py --task slippery_push --out runs/behaviour_prior/slippery_push/seed0
    reskill train --algo behaviour_prior --task slippery_push --out runs/behaviour_prior/slippery_push/seed0  # same

The composition is :mod:`reskill_rl.recipes.ppo`'s with another agent: the actor picks
``g [A] ~ N(loc(s), scale)``, the frozen real NVP maps it to the action ``a = f^-1(g, s)``
(clipped to ``[-1, 1]``), so the untrained policy (``g ~ N(0, I)``: ``init_log_std: 0``) samples
the demonstrations' actions. ``ClipPPOLoss`` and ``GAE`` act on ``g``. The networks read states
through the prior's normaliser (fitted on the demonstrations), as ReSkill's through the skill
model's. Settings: ``recipes/configs/behaviour_prior/default.yaml`` (PPO's, plus ``prior``).
"""

from __future__ import annotations

import copy
import functools
import sys
from dataclasses import dataclass, field

from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import Tensor, nn

from reskill_rl import keys
from reskill_rl.envs.registration import env_class
from reskill_rl.modules import BehaviourPrior, load_behaviour_prior
from reskill_rl.recipes import ppo
from reskill_rl.shipped import resolve_behaviour_prior
from reskill_rl.training.config import PPOConfig

BASE_ACTION = "g"
"""The policy's action: a point of the behaviour prior's Gaussian base space, float32 ``[A]``."""


@dataclass
class BehaviourPriorConfig(ppo.PPORecipeConfig):
    """:class:`~reskill_rl.recipes.ppo.PPORecipeConfig` (its ``normalizer_steps`` unused: the networks
    read the prior's normaliser) plus

    Attributes:
        prior: a shipped behaviour prior (``behaviour_block``) or a ``behaviour_prior.pt``
            (``None``: the task family's shipped one).
        ppo: PPO's :class:`~reskill_rl.training.config.PPOConfig`, its std starting at 1.
    """

    ALGO = "behaviour_prior"
    algo: str = "behaviour_prior"
    prior: str | None = None
    ppo: PPOConfig = field(default_factory=lambda: PPOConfig(init_log_std=0.0))  # g ~ N(0, I) at first


Config = BehaviourPriorConfig
"""The recipe's config, by the name :mod:`reskill_rl.recipes` looks up."""


class PriorAction(nn.Module):
    """``(g [..., A], state [..., S]) -> clip(f^-1(g, s), -1, 1) [..., A]``, the frozen prior's action."""

    def __init__(self, prior: BehaviourPrior) -> None:
        super().__init__()
        self.prior = prior.eval().requires_grad_(False)

    def forward(self, g: Tensor, state: Tensor) -> Tensor:
        return self.prior.action(g, state).clamp(-1.0, 1.0)


class BehaviourPriorAgent(ppo.PPOAgent):
    """:class:`~reskill_rl.recipes.ppo.PPOAgent` over ``g``, the prior's normaliser (a frozen copy),
    and ``policy``: the actor then :class:`PriorAction` (``state -> g, g_log_prob, action``)."""

    action_key, log_prob_key = BASE_ACTION, f"{BASE_ACTION}_log_prob"

    def __init__(self, config: BehaviourPriorConfig, state_dim: int, action_dim: int) -> None:
        prior, _ = load_behaviour_prior(resolve_behaviour_prior(config.prior, config.env_id))
        super().__init__(
            config, state_dim, action_dim, normalizer=copy.deepcopy(prior.normalizer).requires_grad_(False)
        )
        self.to_action = TensorDictModule(PriorAction(prior), in_keys=[BASE_ACTION, keys.STATE], out_keys=["action"])

    @property
    def policy(self) -> TensorDictModuleBase:
        return TensorDictSequential(self.actor, self.to_action)


def check_inputs(config: BehaviourPriorConfig) -> BehaviourPrior:
    """The run's behaviour prior, read before anything is written: a behaviour-prior checkpoint
    (not a skill model's) whose states are the task's; the error names the bad input."""
    prior, _ = load_behaviour_prior(resolve_behaviour_prior(config.prior, config.env_id))
    state_dim = env_class(config.env_id).layout.state_dim
    if int(prior.state_dim) != int(state_dim):
        raise ValueError(
            f"behaviour prior takes states of size {prior.state_dim}, but {config.task} ({config.env_id}) "
            f"gives states of size {state_dim}"
        )
    return prior


train = functools.partial(ppo.train, make_agent=BehaviourPriorAgent, check_inputs=check_inputs)
"""Train per a :class:`BehaviourPriorConfig` (:func:`reskill_rl.recipes.ppo.train` with this agent)."""

evaluator = functools.partial(ppo.evaluator, make_agent=BehaviourPriorAgent)
"""A checkpoint's evaluation (:func:`reskill_rl.recipes.ppo.evaluator` with this agent)."""


if __name__ == "__main__":  # python recipes/THIS.py ARGS: reskill train --recipe THIS.py ARGS
    from reskill_rl.cli import main

    raise SystemExit(main(["train", "--recipe", __file__, *sys.argv[1:]]))
