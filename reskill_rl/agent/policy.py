"""``ReSkillPolicy``: the collector's policy, carrying the residual policy that runs inside the env."""

from __future__ import annotations

from typing import Any

from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.modules import ProbabilisticActor

from reskill_rl.agent.networks import ResidualPolicy


class ReSkillPolicy(TensorDictModuleBase):
    """Acts as the high-level actor (``state -> g``); holds the residual policy as a submodule.

    The residual runs inside :class:`~reskill_rl.agent.skill_env.SkillEnv`, once per inner step.
    Holding it here puts its weights (and the gate's step count) in this module's
    ``state_dict``, so a collector's ``update_policy_weights_()`` carries them to every worker,
    where the env, registered with the worker's collector, reads it (:func:`collector_residual`).
    TorchRL 0.14.1's weight-sync schemes for a module inside an env fail on collector workers
    (``weight_sync_schemes={"env.transform[...]": ...}`` raises ``AttributeError`` in
    ``MultiSyncCollector``; ``docs/agent.md``, "Weights in the workers"); this is the workaround that works.
    """

    def __init__(self, high_level: ProbabilisticActor, residual: ResidualPolicy) -> None:
        super().__init__()
        self.high_level, self.residual = high_level, residual
        self.in_keys, self.out_keys = list(high_level.in_keys), list(high_level.out_keys)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self.high_level(tensordict)


def collector_residual(collector: Any) -> ResidualPolicy | None:
    """The residual policy that ``collector``'s policy carries (a :class:`ReSkillPolicy`'s ``residual``),
    or ``None`` (no collector, or a policy without one): what a skill env registered with the
    collector runs, so a worker runs the weights last synced."""
    residual = getattr(getattr(collector, "policy", None), "residual", None)
    return residual if isinstance(residual, ResidualPolicy) else None
