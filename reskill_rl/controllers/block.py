"""Reactive push and pick-and-place controllers for the block tasks (appendix E.1.1-E.1.2).

Both read the block layout: gripper position and finger opening, block position, goal. They are
good on the empty collection table and, by design, suboptimal downstream: the push controller
assumes the collection table's friction, and pick-and-place never lifts the block more than
3 cm above the table (the paper's setting), so it cannot clear the tray's rim or reach the top
of the blue block. Its reference-code setting (``max_lift=0.10, release_above_goal=True``)
clears both.
"""

from __future__ import annotations

import numpy as np

from reskill_rl.controllers.base import CLOSE, OPEN, Controller, unit
from reskill_rl.envs.layout import BLOCK_LAYOUT
from reskill_rl.envs.scene import BLOCK_HALF

PAPER_MAX_LIFT = 0.03
"""Appendix E.1.2: the pick-and-place controller never lifts the block more than 3 cm (m)."""


class PushController(Controller):
    """Algorithm 2 (reactive push): go behind the block, then push it towards the goal.

    1. block within ``threshold`` of the goal (xy): do nothing;
    2. gripper at the push location (behind the block on the goal line, at block height): push
       towards the goal;
    3. otherwise move to the push location: above it first, then down.
    The gripper is held closed throughout.
    """

    name = "push"
    layout = BLOCK_LAYOUT
    threshold = 0.01
    standoff = BLOCK_HALF + 0.025
    """Distance (m) from the block's centre to the push location, on the far side from the goal."""
    hover = 0.06
    """Height (m) above the block at which the gripper travels to the push location."""

    def act(self, state: np.ndarray) -> np.ndarray:
        grip, block, goal = self.part(state, "grip_pos"), self.part(state, "object_pos"), self.part(state, "goal")
        to_goal = goal[:2] - block[:2]
        if np.linalg.norm(to_goal) < self.threshold:
            return np.array([0.0, 0.0, 0.0, CLOSE])
        direction = unit(to_goal)
        push_xy = block[:2] - self.standoff * direction
        push_z = block[2]
        behind = grip[:2] - block[:2]
        along = behind @ direction  # negative: the gripper is on the far side from the goal
        lateral = np.linalg.norm(behind - along * direction)
        low = grip[2] < block[2] + 0.015
        if low and lateral < 0.012 and -self.standoff - 0.02 < along < 0:
            # In position: push towards just past the goal, steering back onto the goal line
            # (``on_line`` is the point of the block-goal line nearest the gripper).
            on_line = block[:2] + along * direction
            target_xy = goal[:2] + 0.5 * self.standoff * direction + (on_line - grip[:2])
            return np.array([*(0.5 * self.gain * (np.array([*target_xy, push_z]) - grip)), CLOSE])
        if np.linalg.norm(grip[:2] - push_xy) > 0.01:
            # Travel above the block's height, so the gripper never knocks it on the way.
            safe_z = block[2] + self.hover
            if grip[2] < safe_z - 0.02 and np.linalg.norm(grip[:2] - push_xy) > 0.02:
                return self.move_to(grip, np.array([grip[0], grip[1], safe_z]), CLOSE)
            return self.move_to(grip, np.array([*push_xy, safe_z]), CLOSE)
        return self.move_to(grip, np.array([*push_xy, push_z]), CLOSE)


class PickPlaceController(Controller):
    """Algorithm 3 (pick and place), never lifting the block more than ``max_lift`` (3 cm).

    1. block within ``threshold`` of the goal: open the gripper and keep still;
    2. block grasped: carry it to the goal at most ``max_lift`` above the table, then lower it
       (or, with ``release_above_goal``, open the gripper once the block is within
       ``release_radius`` of the point ``max_lift`` above the goal and let it drop);
    3. block between the fingers: close the gripper;
    4. gripper above the block: move down, gripper open;
    5. otherwise move above the block, gripper open.

    Args:
        max_lift: how high (m) the carried block's centre rises above the lower of its start and
            the goal. The paper: 0.03 (appendix E.1.2). The reference code carries it about 0.10
            above the goal (``docs/reference_differences.md`` section 3).
        release_above_goal: drop the block from ``max_lift`` above the goal, as the reference's
            controller does, instead of lowering it onto the goal.
        release_radius: distance (m) from the drop point within which the gripper opens (the
            reference's 1e-3 squared: 3.2 cm).
    """

    name = "pick_place"
    layout = BLOCK_LAYOUT
    threshold = 0.02
    hover = 0.06
    closed_travel = 2 * BLOCK_HALF + 0.002
    """Sum of the two finger joints' travel (m) below which the fingers are closed on the block
    (each finger travels 0.05 m when open and stops at about 0.024 m on a 5 cm block)."""
    REFERENCE_SETTINGS = {"max_lift": 0.10, "release_above_goal": True}
    """The reference code's pick-and-place: carry the block 10 cm above the goal and drop it."""

    def __init__(
        self, max_lift: float = PAPER_MAX_LIFT, release_above_goal: bool = False, release_radius: float = 0.032
    ) -> None:
        if not 0.0 < max_lift <= 0.3:
            raise ValueError(f"pick_place max_lift must be in (0, 0.3] m, got {max_lift!r}")
        if not 0.0 < release_radius <= 0.1:
            raise ValueError(f"pick_place release_radius must be in (0, 0.1] m, got {release_radius!r}")
        self.max_lift, self.release_above_goal, self.release_radius = (
            float(max_lift),
            bool(release_above_goal),
            float(release_radius),
        )

    def settings(self) -> dict:
        return {
            "max_lift": self.max_lift,
            "release_above_goal": self.release_above_goal,
            "release_radius": self.release_radius,
        }

    def act(self, state: np.ndarray) -> np.ndarray:
        grip, block, goal = self.part(state, "grip_pos"), self.part(state, "object_pos"), self.part(state, "goal")
        travel = self.part(state, "fingers").sum()
        to_goal = goal - block
        if np.linalg.norm(to_goal) < self.threshold:
            return np.array([0.0, 0.0, 0.0, OPEN])
        if (
            self.release_above_goal
            and np.linalg.norm(goal + np.array([0.0, 0.0, self.max_lift]) - block) < self.release_radius
        ):
            return np.array([0.0, 0.0, 0.0, OPEN])  # over the goal at the carry height: drop it
        offset = block - grip
        between = np.linalg.norm(offset[:2]) < 0.012 and abs(offset[2]) < 0.012
        if between and travel < self.closed_travel:
            # Grasped: carry at the lift height, then lower onto the goal (or over it, to drop).
            carry_z = (goal[2] if self.release_above_goal else min(goal[2], block[2])) + self.max_lift
            if np.linalg.norm(to_goal[:2]) > 0.01 and block[2] < carry_z - 0.01:
                return self.move_to(grip, np.array([grip[0], grip[1], carry_z]), CLOSE)
            if np.linalg.norm(to_goal[:2]) > 0.01 or self.release_above_goal:
                return self.move_to(grip, grip + np.array([*to_goal[:2], carry_z - block[2]]), CLOSE)
            return self.move_to(grip, grip + to_goal, CLOSE)
        if between:
            return np.array([0.0, 0.0, 0.0, CLOSE])
        if np.linalg.norm(offset[:2]) < 0.01:
            return self.move_to(grip, block, OPEN)
        above = block + np.array([0.0, 0.0, self.hover])
        if grip[2] < block[2] + 0.03 and np.linalg.norm(offset[:2]) > 0.02:
            return self.move_to(grip, np.array([grip[0], grip[1], above[2]]), OPEN)
        return self.move_to(grip, above, OPEN)
