"""Hierarchical Actor-Critic's acting side (Levy et al., ICLR 2019): the goal space and the two-level policy.

HAC's levels act on the task's goals: the high level proposes a subgoal in the goal space (the
object's position, ``achieved_goal`` ``[G]``) and the low level, a goal-conditioned policy on raw
actions, tries to reach it within H env steps. Both read the flat ``state`` layout
(``observation`` then the goal ``[G]``, :mod:`reskill_rl.envs.layout`): the high level with the
task's ``desired_goal`` in the goal slot, the low level with its subgoal there
(:func:`with_goal`).

:class:`HACPolicy` runs both levels as one TorchRL policy module, so TorchRL's ``Collector`` and
``env.rollout`` drive it; it keeps, per env, the current subgoal and its step count, and writes the
subgoal bookkeeping (:data:`~reskill_rl.keys.SUBGOAL`, ...) into each step for the hindsight
relabelling of :mod:`reskill_rl.agent.hindsight`. Nothing in TorchRL executes a hierarchy of
goal-conditioned policies or draws HAC's subgoal tests, so this module is written by hand.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor, nn
from torchrl.envs.utils import ExplorationType, exploration_type

from reskill_rl import keys
from reskill_rl.envs.registration import register_envs


def with_goal(state: Tensor, goal: Tensor) -> Tensor:
    """``state [..., S]`` with its goal slot (the last ``G`` entries) replaced by ``goal [..., G]``."""
    return torch.cat([state[..., : state.shape[-1] - goal.shape[-1]], goal], dim=-1)


class SubgoalBox:
    """The high level's action space: subgoals in the box ``centre +- half_range`` (m, ``[G]`` each),
    written as actions in ``[-1, 1]^G``."""

    def __init__(self, centre: Sequence[float], half_range: Sequence[float]) -> None:
        self.centre = torch.as_tensor(centre, dtype=torch.float32)
        self.half_range = torch.as_tensor(half_range, dtype=torch.float32)
        if self.centre.shape != self.half_range.shape or self.centre.ndim != 1 or not (self.half_range > 0).all():
            raise ValueError(
                f"the subgoal box needs a centre and a positive half range of one size, got {centre} and {half_range}"
            )

    @property
    def dim(self) -> int:
        return self.centre.numel()

    def to_goal(self, action: Tensor) -> Tensor:
        """Actions ``[..., G]`` in ``[-1, 1]`` -> subgoals ``[..., G]`` (m)."""
        return self.centre + self.half_range * action

    def to_action(self, goal: Tensor) -> Tensor:
        """Goals ``[..., G]`` (m) -> actions ``[..., G]``, clipped to ``[-1, 1]`` (a goal outside the box,
        a block knocked off the table, becomes the box's nearest point)."""
        return ((goal - self.centre) / self.half_range).clamp(-1.0, 1.0)


def within(achieved: Tensor, goal: Tensor, threshold: float) -> Tensor:
    """The subgoal test: ``|achieved - goal| < threshold`` (m, Euclidean over ``[..., G]``), bool ``[...]``."""
    return (achieved - goal).norm(dim=-1) < threshold


class TaskGoalTest:
    """The task's own goal test for any goal (what goal relabelling needs): its gymnasium env's
    ``compute_reward(achieved_goal, desired_goal)`` (:meth:`~reskill_rl.envs.fetch_base.FetchTaskEnv.compute_reward`:
    the distance threshold, or Table Cleanup's "inside the tray"), on one env instance made for it.

    Args:
        env_id: a registered task. overrides: its task overrides (``horizon`` is ignored).
    """

    def __init__(self, env_id: str, overrides: dict) -> None:
        register_envs()
        settings = {k: v for k, v in overrides.items() if k != "horizon"}
        self.env = gym.make(env_id, disable_env_checker=True, **settings).unwrapped

    def __call__(self, achieved: Tensor, goal: Tensor) -> Tensor:
        """bool ``[...]``: whether ``achieved [..., G]`` satisfies the goal ``goal [..., G]``."""
        reward = self.env.compute_reward(achieved.detach().cpu().numpy(), goal.detach().cpu().numpy(), None)
        return torch.as_tensor(reward > 0.5).reshape(achieved.shape[:-1])

    def close(self) -> None:
        self.env.close()


class HACPolicy(TensorDictModuleBase):
    """The two levels as one policy over a batch of envs ``[N]``; the per-env state (subgoal, steps
    into it, whether it is tested) lives in this module, reset where ``is_init`` is set.

    On each step, an env whose episode just began, whose subgoal was reached (:func:`within`
    ``threshold``) or whose low level has had ``horizon`` steps gets a new subgoal from ``high``
    (``state -> [-1, 1]^G``, mapped through ``box``). The low level acts ``low(with_goal(state,
    subgoal))`` (``[A]`` in ``[-1, 1]``).

    Exploration (only under TorchRL's ``ExplorationType.RANDOM``, the collector's): each level's
    action is, with probability ``random_action_prob``, uniform in ``[-1, 1]``, else its actor's
    plus Gaussian noise of std ``noise`` (per level), clipped; a new subgoal is tested with
    probability ``test_prob``: for its whole segment the low level acts without noise. Under any
    other exploration type (evaluation) both levels are greedy and nothing is tested.

    Reads ``state [S]``, ``achieved_goal [G]``, ``is_init [1]``; writes ``action [A]`` and
    :data:`~reskill_rl.keys.SUBGOAL`, :data:`~reskill_rl.keys.SUBGOAL_ACTION`,
    :data:`~reskill_rl.keys.NEW_SUBGOAL`, :data:`~reskill_rl.keys.SUBGOAL_TEST`.

    Args:
        high, low: the levels' deterministic actors, modules on tensors. box: the subgoal box.
        horizon: H, the low level's steps per subgoal. threshold: the subgoal test's radius (m).
        noise: ``(high, low)`` exploration std, in units of the ``[-1, 1]`` action range.
        random_action_prob, test_prob: as above.
    """

    in_keys = [keys.STATE, keys.ACHIEVED_GOAL, "is_init"]
    out_keys = ["action", keys.SUBGOAL, keys.SUBGOAL_ACTION, keys.NEW_SUBGOAL, keys.SUBGOAL_TEST]

    def __init__(
        self,
        high: nn.Module,
        low: nn.Module,
        box: SubgoalBox,
        horizon: int,
        threshold: float,
        noise: tuple[float, float],
        random_action_prob: float,
        test_prob: float,
    ) -> None:
        super().__init__()
        self.high, self.low, self.box = high, low, box
        self.horizon, self.threshold = horizon, threshold
        self.noise, self.random_action_prob, self.test_prob = noise, random_action_prob, test_prob
        self.subgoal_action: Tensor | None = None  # [N, G], and below [N, G], [N], [N]
        self.subgoal: Tensor | None = None
        self.steps: Tensor | None = None
        self.tested: Tensor | None = None

    def _explore(self, action: Tensor, std: float, where: Tensor) -> Tensor:
        """``action [N, D]`` with HAC's exploration on the rows ``where [N]``: uniform with
        probability ``random_action_prob``, else Gaussian noise of std ``std``; clipped to ``[-1, 1]``."""
        noisy = action + std * torch.randn_like(action)
        uniform = torch.rand(action.shape[0], 1) < self.random_action_prob
        noisy = torch.where(uniform, torch.rand_like(action) * 2 - 1, noisy).clamp(-1.0, 1.0)
        return torch.where(where.unsqueeze(-1), noisy, action)

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        state, achieved = tensordict.get(keys.STATE), tensordict.get(keys.ACHIEVED_GOAL)
        init = tensordict.get("is_init").reshape(-1)
        n = state.shape[0]
        if self.subgoal is None or self.subgoal.shape[0] != n:
            self.subgoal_action, self.subgoal = torch.zeros(n, self.box.dim), torch.zeros(n, self.box.dim)
            self.steps, self.tested = torch.zeros(n, dtype=torch.long), torch.zeros(n, dtype=torch.bool)
            init = torch.ones(n, dtype=torch.bool)
        explore = exploration_type() == ExplorationType.RANDOM
        new = init | (self.steps >= self.horizon) | within(achieved, self.subgoal, self.threshold)
        if new.any():
            proposal = self.high(state)
            if explore:
                proposal = self._explore(proposal, self.noise[0], torch.ones(n, dtype=torch.bool))
            self.subgoal_action = torch.where(new.unsqueeze(-1), proposal, self.subgoal_action)
            self.subgoal = self.box.to_goal(self.subgoal_action)
            self.steps = torch.where(new, 0, self.steps)
            draw = torch.rand(n) < self.test_prob if explore else torch.zeros(n, dtype=torch.bool)
            self.tested = torch.where(new, draw, self.tested)
        action = self.low(with_goal(state, self.subgoal))
        if explore:
            action = self._explore(action, self.noise[1], ~self.tested)
        self.steps = self.steps + 1
        tensordict.set("action", action)
        tensordict.set(keys.SUBGOAL, self.subgoal.clone())
        tensordict.set(keys.SUBGOAL_ACTION, self.subgoal_action.clone())
        tensordict.set(keys.NEW_SUBGOAL, new.unsqueeze(-1))
        tensordict.set(keys.SUBGOAL_TEST, self.tested.unsqueeze(-1).clone())
        return tensordict
