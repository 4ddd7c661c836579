"""The Franka arm of the kitchen controllers: operational-space control in FrankaKitchen-v1's joint-velocity actions.

:class:`KitchenArm` poses a private copy of the kitchen's MuJoCo model at the flat state and turns
a waypoint (position and orientation of the hand's ``end_effector`` site) into one env action: the
pose error as a per-step twist, through the site Jacobian (``mujoco.mj_jacSite``) by damped least
squares, a null-space pull to the start posture and push from joint limits, and gravity's sag
added (:mod:`reskill_rl.controllers.kitchen` says why). The sub-task controllers build on it.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium_robotics
import mujoco
import numpy as np

from reskill_rl.controllers.base import unit

KITCHEN_XML = (
    Path(gymnasium_robotics.__file__).parent / "envs/assets/kitchen_franka/kitchen_assets/kitchen_env_model.xml"
)
"""FrankaKitchen-v1's scene and robot: the model the env simulates."""
RADIANS_PER_ACTION = 0.16
"""Joint travel (rad) one action unit commands in one env step: FrankaKitchen-v1 scales an action
by 2 rad/s and steps 0.08 s."""
ARM_JOINTS = 7


def rotation_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """The rotation (axis times angle, rad, world frame) ``[3]`` taking rotation matrix
    ``current`` ``[3, 3]`` to ``target`` ``[3, 3]``."""
    quat, error = np.empty(4), np.empty(3)
    mujoco.mju_mat2Quat(quat, (target @ current.T).ravel())
    mujoco.mju_quat2Vel(error, quat, 1.0)
    return error


def clip_norm(vector: np.ndarray, limit: float) -> np.ndarray:
    """``vector`` shortened to length ``limit`` if longer."""
    norm = np.linalg.norm(vector)
    return vector * (limit / norm) if norm > limit else vector


def segment_distance(point: np.ndarray, start: np.ndarray, end: np.ndarray) -> float:
    """Distance (m) from ``point`` ``[3]`` to the segment from ``start`` ``[3]`` to ``end`` ``[3]``."""
    along = end - start
    share = np.clip((point - start) @ along / max(along @ along, 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(point - start - share * along))


def hand_rotation(approach: np.ndarray, fingers: np.ndarray) -> np.ndarray:
    """The hand's rotation ``[3, 3]`` whose z axis (pointing out between the fingers) is ``approach``
    and whose y axis (the fingers' travel) is ``fingers`` made orthogonal to it."""
    z = unit(np.asarray(approach, dtype=float))
    y = unit(np.asarray(fingers, dtype=float) - (np.asarray(fingers) @ z) * z)
    return np.column_stack([np.cross(y, z), y, z])


class KitchenArm:
    """The kitchen's MuJoCo model posed at a state, for the hand's pose, its Jacobian and the frames
    of the parts; a scratch copy, so the env's own simulation is never touched.

    Args:
        gain: multiple of the position and orientation error the hand is asked to close per step
            (over 1: the joints' servos, damped, cover only about half of a commanded step in one
            env step; it also sets how firmly the hand holds against the demonstrations' noise).
        max_step: the most the hand is asked to move per step (m).
        max_turn: the most the hand is asked to turn per step (rad), and each joint to turn on the
            way back to the start posture (:meth:`home_action`).
        damping: damped-least-squares damping (m, rad), which keeps steps bounded near singularities.
        rest_gain: share of the distance to the start posture each joint is pulled per step, in the
            Jacobian's null space (keeps the elbow where the scene leaves room for it).
        limit_margin: distance (rad) from each joint's limit inside which the arm's step stops.
        limit_zone: distance (rad) from the limit margin inside which the null space pushes a joint
            back.
        limit_gain: that push (rad per step) at the limit margin.
    """

    def __init__(
        self,
        gain: float = 1.5,
        max_step: float = 0.05,
        max_turn: float = 0.15,
        damping: float = 0.05,
        rest_gain: float = 0.05,
        limit_margin: float = 0.05,
        limit_zone: float = 0.3,
        limit_gain: float = 0.05,
    ) -> None:
        self.model = mujoco.MjModel.from_xml_path(str(KITCHEN_XML))
        self.data = mujoco.MjData(self.model)
        self.hand = self.model.site("end_effector").id
        self.rest = self.model.key_qpos[0][:ARM_JOINTS].copy()
        low, high = self.model.jnt_range[:ARM_JOINTS].T
        self.low, self.high = low + limit_margin, high - limit_margin
        self.gain, self.max_step, self.max_turn = gain, max_step, max_turn
        self.damping, self.rest_gain = damping, rest_gain
        self.limit_zone, self.limit_gain = limit_zone, limit_gain
        self._jacp, self._jacr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        self._bias = np.zeros(self.model.nv)
        self.data.qpos[:ARM_JOINTS] = self.rest
        mujoco.mj_kinematics(self.model, self.data)
        self.home = self.hand_pose()[0]
        """The hand's position (m) ``[3]`` in the start posture."""

    def pose(self, state: np.ndarray) -> None:
        """Set the model's joints to the kitchen state ``[59]`` and compute its kinematics."""
        self.data.qpos[:9] = state[:9]
        self.data.qpos[9:] = state[18:39]
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def hand_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The hand site's position (m) ``[3]`` and rotation ``[3, 3]``."""
        return self.data.site_xpos[self.hand].copy(), self.data.site_xmat[self.hand].reshape(3, 3).copy()

    def qpos_index(self, joint: str) -> int:
        return int(self.model.jnt_qposadr[self.model.joint(joint).id])

    def frame(self, body: str, joint: str, value: float) -> tuple[np.ndarray, np.ndarray]:
        """Position ``[3]`` and rotation ``[3, 3]`` of ``body`` with ``joint`` set to ``value`` (rad or
        m), the other joints as posed; the pose is restored afterwards."""
        index = self.qpos_index(joint)
        actual = self.data.qpos[index]
        self.data.qpos[index] = value
        mujoco.mj_kinematics(self.model, self.data)
        body_id = self.model.body(body).id
        pos, rot = self.data.xpos[body_id].copy(), self.data.xmat[body_id].reshape(3, 3).copy()
        self.data.qpos[index] = actual
        mujoco.mj_kinematics(self.model, self.data)
        return pos, rot

    def joint_step(self, target_pos: np.ndarray, target_rot: np.ndarray) -> np.ndarray:
        """Arm joint step (rad) ``[7]`` that moves the hand towards ``target_pos`` (m) and
        ``target_rot`` ``[3, 3]`` by at most ``max_step`` and ``max_turn``: damped least squares on
        the site Jacobian, with the null-space pull to the start posture and push off the limits. A
        joint whose step would pass its limit margin is held at the margin and the step solved again
        for the other joints, so the hand keeps its direction."""
        hand_pos, hand_rot = self.hand_pose()
        twist = np.concatenate(
            [
                clip_norm(self.gain * (target_pos - hand_pos), self.max_step),
                clip_norm(self.gain * rotation_error(target_rot, hand_rot), self.max_turn),
            ]
        )
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.hand)
        jacobian = np.vstack([self._jacp, self._jacr])[:, :ARM_JOINTS]  # [6, 7]
        q = self.data.qpos[:ARM_JOINTS]
        low, high = np.minimum(self.low - q, 0.0), np.maximum(self.high - q, 0.0)
        free = np.ones(ARM_JOINTS, dtype=bool)
        fixed = np.zeros(ARM_JOINTS)
        while True:
            step = fixed + self._least_squares(jacobian * free, twist - jacobian @ fixed, q) * free
            blocked = free & ((step < low) | (step > high))
            if not blocked.any():
                return step
            fixed[blocked] = np.clip(step, low, high)[blocked]
            free &= ~blocked

    def _least_squares(self, jacobian: np.ndarray, twist: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Damped least-squares joint step ``[7]`` for ``twist`` ``[6]`` with ``jacobian`` ``[6, 7]``
        (the columns of joints held at a limit zeroed), plus the null-space pull to the start posture."""
        damped = np.linalg.solve(jacobian @ jacobian.T + self.damping**2 * np.eye(6), np.eye(6))
        inverse = jacobian.T @ damped  # [7, 6]
        null_space = np.eye(ARM_JOINTS) - inverse @ jacobian
        return inverse @ twist + null_space @ (self.rest_gain * (self.rest - q) + self.limit_push(q))

    def limit_push(self, q: np.ndarray) -> np.ndarray:
        """Joint step (rad) ``[7]`` away from any limit ``q`` is within ``limit_zone`` of, growing to
        ``limit_gain`` at the limit margin: in the null space it turns the elbow so that no joint
        runs out of travel before the hand reaches its waypoint."""
        below = np.clip(1.0 - (q - self.low) / self.limit_zone, 0.0, 1.0)
        above = np.clip(1.0 - (self.high - q) / self.limit_zone, 0.0, 1.0)
        return self.limit_gain * (below - above)

    def sag(self) -> np.ndarray:
        """How far (rad) ``[7]`` gravity holds each arm joint short of its position servo's target:
        the gravity torque at the posed state over the servo's stiffness. FrankaKitchen-v1 sets the
        target a step's travel from the current joints, so without this the arm sinks."""
        mujoco.mj_rne(self.model, self.data, 0, self._bias)
        return self._bias[:ARM_JOINTS] / self.model.actuator_gainprm[:ARM_JOINTS, 0]

    def home_action(self, fingers: float) -> np.ndarray:
        """The env action ``[9]`` that moves the arm back to its start posture joint by joint
        (``gain`` of the way per step, at most ``max_turn`` rad per joint), with ``fingers``."""
        q = self.data.qpos[:ARM_JOINTS]
        return self._as_action(np.clip(self.gain * (self.rest - q), -self.max_turn, self.max_turn), fingers)

    def action(self, target_pos: np.ndarray, target_rot: np.ndarray, fingers: float) -> np.ndarray:
        """The env action ``[9]`` for a hand waypoint: the arm's joint step plus the gravity sag in
        action units, scaled down as a whole if any entry would pass 1 (so the hand keeps its
        direction), and the fingers' command (+1 open, -1 close) for both fingers."""
        return self._as_action(self.joint_step(target_pos, target_rot), fingers)

    def _as_action(self, step: np.ndarray, fingers: float) -> np.ndarray:
        """The env action ``[9]`` for the arm joint step ``step`` (rad) ``[7]`` and the fingers' command."""
        arm = (step + self.sag()) / RADIANS_PER_ACTION
        arm /= max(1.0, float(np.abs(arm).max()))
        return np.concatenate([arm, [fingers, fingers]])
