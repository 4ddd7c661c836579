"""HAC's transitions from a collected episode: hindsight action and goal transitions, subgoal-test penalties.

Levy et al. (ICLR 2019), section 4, as their reference code builds them, for two levels. An episode
of T env steps, collected with :class:`~reskill_rl.agent.hac.HACPolicy`, splits into segments, one
per subgoal (a segment starts where :data:`~reskill_rl.keys.NEW_SUBGOAL` is set). With ``ag'_t``
the achieved goal after step t:

- **low level** (input ``with_goal(state, subgoal)``, action the env action): each step, reward
  ``0`` and terminal (discount 0) where ``ag'_t`` reaches the subgoal (``reached_low``), else
  ``-1``; then **hindsight goal** copies of the segment's steps, the subgoal replaced by ``ag'_j``
  for ``goals`` indices ``j`` of the segment (its last step always, the others uniform), the
  reward and the terminal flag recomputed.
- **high level** (input the state with the task goal, action the subgoal in ``[-1, 1]``): one
  **hindsight action** transition per segment, from the segment's first state to its last next
  state, whose action is the subgoal actually achieved (``ag'`` at the segment's end, as an
  action of the box) unless the subgoal was reached (then the subgoal itself), reward ``0`` and
  terminal where the task's goal test ``reached_high`` holds, else ``-1``; a **subgoal-test
  penalty** transition (the proposed subgoal, reward ``-H``, terminal) for each tested segment
  whose subgoal was missed; and hindsight goal copies of the hindsight action transitions, the
  goal replaced by ``ag'`` at the end of ``goals`` segments (the last always).

Every transition is a TensorDict row of ``state [S]``, ``action [A]``, ``("next", "state")``,
``("next", "reward") [1]``, ``("next", "done")`` and ``("next", "terminated")`` (bool ``[1]``, equal),
the layout TorchRL's ``DDPGLoss`` reads. TorchRL has no HAC (nor a hindsight relabelling that
recomputes a task's own goal test on segments), so this is written by hand.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor

from reskill_rl import keys
from reskill_rl.agent.hac import SubgoalBox, with_goal

GoalTest = Callable[[Tensor, Tensor], Tensor]
"""``(achieved [..., G], goal [..., G]) -> bool [...]``."""

EPISODE_KEYS = (
    keys.STATE,
    "action",
    keys.SUBGOAL,
    keys.SUBGOAL_ACTION,
    keys.NEW_SUBGOAL,
    keys.SUBGOAL_TEST,
    ("next", keys.STATE),
    ("next", keys.ACHIEVED_GOAL),
    ("next", "done"),
)
"""What the relabelling reads of each collected step."""

PARTS = ("low", "low_goal", "high_action", "high_penalty", "high_goal")
"""The kinds of transition :func:`hac_transitions` returns, in order."""


def goal_transitions(
    state: Tensor, action: Tensor, next_state: Tensor, next_achieved: Tensor, goal: Tensor, reached: GoalTest
) -> TensorDict:
    """Transitions ``[M]`` toward ``goal [M, G]`` (written into both states' goal slots): reward ``0``
    and terminal where ``reached(next_achieved, goal)``, else ``-1`` and not terminal."""
    done = reached(next_achieved, goal).unsqueeze(-1)
    return transitions(with_goal(state, goal), action, with_goal(next_state, goal), done.float() - 1.0, done)


def transitions(state: Tensor, action: Tensor, next_state: Tensor, reward: Tensor, terminal: Tensor) -> TensorDict:
    """The rows ``[M]`` the losses read: ``state [M, S]``, ``action [M, A]``, ``next_state [M, S]``,
    ``reward [M, 1]``, ``terminal`` bool ``[M, 1]`` (``done`` and ``terminated``)."""
    return TensorDict(
        {
            keys.STATE: state,
            "action": action,
            "next": {
                keys.STATE: next_state,
                "reward": reward,
                "done": terminal.clone(),
                "terminated": terminal.clone(),
            },
        },
        batch_size=[state.shape[0]],
    )


def goal_indices(n: int, goals: int) -> Tensor:
    """``min(goals, n)`` indices into ``n`` transitions: ``n - 1`` and the others uniform (torch's RNG)."""
    k = min(goals, n)
    return torch.cat([torch.randint(n, (k - 1,)), torch.tensor([n - 1])])


def hindsight_goals(
    state: Tensor, action: Tensor, next_state: Tensor, next_achieved: Tensor, goals: int, reached: GoalTest
) -> TensorDict:
    """Copies of the transitions ``[n]`` toward the goal achieved after ``goals`` of them
    (:func:`goal_indices`), all ``n`` relabelled for each: ``[min(goals, n) * n]``."""
    n = state.shape[0]
    picked = next_achieved[goal_indices(n, goals)]  # [k, G]
    goal = picked.unsqueeze(1).expand(-1, n, -1).reshape(-1, picked.shape[-1])

    def tile(x: Tensor) -> Tensor:
        return x.repeat(picked.shape[0], *([1] * (x.ndim - 1)))

    return goal_transitions(tile(state), tile(action), tile(next_state), tile(next_achieved), goal, reached)


def hac_transitions(
    episode: TensorDictBase, box: SubgoalBox, horizon: int, goals: int, reached_low: GoalTest, reached_high: GoalTest
) -> dict[str, TensorDict]:
    """Every transition of one episode ``[T]`` (the keys :data:`EPISODE_KEYS`), by kind (:data:`PARTS`).

    Args:
        episode: one env's consecutive steps from a reset to the episode's end (or any cut of it
            starting at a subgoal). box: the subgoal box. horizon: H, the penalty is ``-H``.
        goals: hindsight goals per segment (low level) and per episode (high level).
        reached_low: the subgoal test. reached_high: the task's goal test.
    """
    state, action = episode.get(keys.STATE), episode.get("action")
    next_state, next_achieved = episode.get(("next", keys.STATE)), episode.get(("next", keys.ACHIEVED_GOAL))
    subgoal, subgoal_action = episode.get(keys.SUBGOAL), episode.get(keys.SUBGOAL_ACTION)
    starts = episode.get(keys.NEW_SUBGOAL).reshape(-1).clone()
    starts[0] = True
    first = starts.nonzero().squeeze(-1)  # [K] segment starts
    last = torch.cat([first[1:], torch.tensor([starts.numel()])]) - 1  # [K] segment ends (inclusive)

    low = goal_transitions(state, action, next_state, next_achieved, subgoal, reached_low)
    low_goal = [
        hindsight_goals(
            state[b : e + 1], action[b : e + 1], next_state[b : e + 1], next_achieved[b : e + 1], goals, reached_low
        )
        for b, e in zip(first.tolist(), last.tolist(), strict=True)
    ]

    end_achieved = next_achieved[last]  # [K, G]
    hit = reached_low(end_achieved, subgoal[first])  # [K]
    hindsight_action = torch.where(hit.unsqueeze(-1), subgoal_action[first], box.to_action(end_achieved))
    high_state, high_next = state[first], next_state[last]
    task_goal = high_next[:, -end_achieved.shape[-1] :]
    high_action = goal_transitions(high_state, hindsight_action, high_next, end_achieved, task_goal, reached_high)
    missed = episode.get(keys.SUBGOAL_TEST).reshape(-1)[first] & ~hit
    m = int(missed.sum())
    high_penalty = transitions(
        with_goal(high_state[missed], task_goal[missed]),
        subgoal_action[first][missed],
        high_next[missed],
        torch.full((m, 1), -float(horizon)),
        torch.ones(m, 1, dtype=torch.bool),
    )
    high_goal = hindsight_goals(high_state, hindsight_action, high_next, end_achieved, goals, reached_high)
    return {
        "low": low,
        "low_goal": torch.cat(low_goal),
        "high_action": high_action,
        "high_penalty": high_penalty,
        "high_goal": high_goal,
    }


def complete_episodes(
    data: TensorDictBase, carry: list[TensorDictBase | None]
) -> tuple[list[TensorDictBase], list[TensorDictBase | None]]:
    """The episodes that ended in a collected batch ``data [N, T]`` (:data:`EPISODE_KEYS`), each
    ``[T_e]``, with their beginnings from earlier batches (``carry``, per env); returns them and
    the new carry (each env's unfinished episode so far, or ``None``)."""
    episodes, rest = [], []
    for n in range(data.shape[0]):
        steps = data[n].select(*EPISODE_KEYS)
        if carry[n] is not None:
            steps = torch.cat([carry[n], steps])
        ends = steps.get(("next", "done")).reshape(-1).nonzero().squeeze(-1).tolist()
        start = 0
        for end in ends:
            episodes.append(steps[start : end + 1])
            start = end + 1
        rest.append(steps[start:] if start < steps.shape[0] else None)
    return episodes, rest
