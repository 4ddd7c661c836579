"""Reactive hook controller for the hook tasks (appendix E.1.3, Algorithm 4).

The object starts beyond the arm's reach. The controller grasps the hook's handle, lifts it,
places the hook's head beyond the object and to its side, lowers it, and pulls the object to the
goal. It reads the hook layout (hook pose, object, goal) and the hook geometry of
:class:`reskill_rl.envs.scene.Hook`. It is good on the empty table with the 5 cm block and
suboptimal on Complex Hook, where objects differ in shape and mass and bumps catch the hook.
"""

from __future__ import annotations

import numpy as np
from gymnasium_robotics.utils.rotations import euler2mat

from reskill_rl.controllers.base import CLOSE, OPEN, Controller, unit
from reskill_rl.envs.layout import HOOK_LAYOUT
from reskill_rl.envs.scene import BLOCK_HALF, TABLE_TOP_Z, Hook


class HookController(Controller):
    """Algorithm 4 (reactive hook).

    1. object within ``threshold`` of the goal (xy): keep still;
    2. hook not grasped: move above its handle, descend, close the gripper;
    3. hook not in position: lift it and carry it until its head sits beyond the object (on the
       far side from the goal) and overlaps the object sideways, then lower it to the table;
    4. otherwise pull along the object-to-goal direction.
    """

    name = "hook"
    layout = HOOK_LAYOUT
    threshold = 0.01
    carry_z = 0.5
    """Gripper height (m) at which the hook is carried, its head clear of the object's top."""
    pull_speed = 0.4
    """Action magnitude of the pull (0.4 x 5 cm per step)."""

    def __init__(self, hook: Hook = Hook(), object_half: float = BLOCK_HALF):
        self.hook = hook
        self.object_half = object_half  # the controller assumes the collection block's size
        self.sweep_z = TABLE_TOP_Z + hook.bar_half[2] + 0.003
        self.head_inner_x = hook.head_pos[0] - hook.head_half[0]  # head face towards the handle
        self.head_span = (hook.head_pos[1] - hook.head_half[1], hook.head_pos[1] + hook.head_half[1])

    def grasp_point(self, hook_pos: np.ndarray, hook_rot: np.ndarray) -> np.ndarray:
        """World position of the hook's handle (m), from the hook's pose."""
        return hook_pos + euler2mat(hook_rot)[:, 0] * self.hook.grasp_offset

    def act(self, state: np.ndarray) -> np.ndarray:
        grip, obj, goal = self.part(state, "grip_pos"), self.part(state, "object_pos"), self.part(state, "goal")
        hook_pos, hook_rot = self.part(state, "hook_pos"), self.part(state, "hook_rot")
        travel = self.part(state, "fingers").sum()
        to_goal = goal[:2] - obj[:2]
        if np.linalg.norm(to_goal) < self.threshold:
            return np.array([0.0, 0.0, 0.0, CLOSE])
        handle = self.grasp_point(hook_pos, hook_rot)
        offset = handle - grip
        holding = np.linalg.norm(offset) < 0.03 and travel < 0.045
        if not holding:
            return self._grasp(grip, handle, offset)
        # Where the hook's origin goes: head 2 cm beyond the object, object inside the head's span.
        target_xy = obj[:2] + np.array([self.object_half + 0.02 - self.head_inner_x, -0.06])
        miss = target_xy - hook_pos[:2]
        if self._in_position(hook_pos, obj):
            direction = unit(to_goal)
            return np.array([*(self.pull_speed * direction), self.gain * (self.sweep_z - grip[2]), CLOSE])
        if np.linalg.norm(miss) > 0.015:
            if hook_pos[2] < self.carry_z - 0.03 and np.linalg.norm(miss) > 0.03:
                return self.move_to(grip, np.array([grip[0], grip[1], self.carry_z]), CLOSE)
            return self.move_to(grip, np.array([grip[0] + miss[0], grip[1] + miss[1], self.carry_z]), CLOSE)
        return self.move_to(grip, np.array([grip[0] + miss[0], grip[1] + miss[1], self.sweep_z]), CLOSE)

    def _in_position(self, hook_pos: np.ndarray, obj: np.ndarray) -> bool:
        """The hook is down on the table with its head just beyond the object, overlapping it."""
        head_face = hook_pos[0] + self.head_inner_x
        beyond = obj[0] + self.object_half - 0.005 < head_face < obj[0] + self.object_half + 0.06
        side = hook_pos[1] + self.head_span[0] + 0.02 < obj[1] < hook_pos[1] + self.head_span[1] - 0.02
        return bool(beyond and side and hook_pos[2] < self.sweep_z + 0.01)

    def _grasp(self, grip, handle, offset) -> np.ndarray:
        if np.linalg.norm(offset[:2]) > 0.01:
            above = handle + np.array([0.0, 0.0, 0.08])
            if grip[2] < handle[2] + 0.04 and np.linalg.norm(offset[:2]) > 0.02:
                return self.move_to(grip, np.array([grip[0], grip[1], above[2]]), OPEN)
            return self.move_to(grip, above, OPEN)
        if offset[2] < -0.008:
            return self.move_to(grip, handle, OPEN)
        return np.array([0.0, 0.0, 0.0, CLOSE])
