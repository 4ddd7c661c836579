"""The flat state layout, defined once for every controller, metric and plot.

Every task's gymnasium observation is a goal dict; the flat policy state is
``concat(observation, desired_goal)``. Positions are in metres in the world frame; velocities
are displacements per env step (m/step or rad/step, i.e. velocity times ``dt``), as in
gymnasium-robotics.

Block tasks (19-d observation + 3-d goal = 22-d state):

======================  =======  ==============================================
name                    slice    meaning
======================  =======  ==============================================
``grip_pos``            0:3      gripper (``robot0:grip`` site) position
``fingers``             3:5      right and left finger joint positions (m)
``grip_vel``            5:8      gripper linear velocity
``finger_vel``          8:10     finger joint velocities
``object_pos``          10:13    object position
``object_rel_pos``      13:16    object position minus gripper position
``object_rel_vel``      16:19    object linear velocity minus gripper velocity
``goal``                19:22    ``desired_goal``
======================  =======  ==============================================

Hook tasks (40-d observation + 3-d goal = 43-d state): the same first 19 entries, then

======================  =======  ==============================================
``object_rot``          19:22    object orientation (xyz Euler angles, rad)
``object_ang_vel``      22:25    object angular velocity
``hook_pos``            25:28    hook position (its body origin, the bar's centre)
``hook_rot``            28:31    hook orientation (xyz Euler angles, rad)
``hook_vel``            31:34    hook linear velocity
``hook_ang_vel``        34:37    hook angular velocity
``hook_rel_pos``        37:40    hook position minus gripper position
``goal``                40:43    ``desired_goal``
======================  =======  ==============================================

gymnasium-robotics' own Fetch tasks (e.g. ``FetchPush-v4``) have a 25-d ``observation``: ``grip_pos``
(0:3), ``object_pos`` (3:6), ``object_rel_pos`` (6:9), ``gripper_state`` (9:11, the finger joints),
``object_rot`` (11:14), ``object_velp`` (14:17, already minus the gripper's), ``object_velr`` (17:20),
``grip_velp`` (20:23), ``gripper_vel`` (23:25), velocities per env step as here. Its entries
:data:`FETCH_BLOCK_OBSERVATION` are the block observation, in this layout's order (``object_rot``
and ``object_velr`` are dropped); :func:`fetch_block_state` builds the 22-d block state from it.

Franka Kitchen (59-d observation, no goal: 59-d state; ``reskill/FrankaKitchen-v0``), gymnasium-robotics'
``FrankaKitchen-v1`` observation, velocities in rad/s or m/s as MuJoCo's ``qvel``:

======================  =======  ==============================================
``robot_qpos``          0:9      the 7 arm joint angles and the 2 finger joints
``robot_qvel``          9:18     their velocities
``object_qpos``         18:39    burner knobs and burners, light, cabinets, microwave, kettle pose
``object_qvel``         39:59    their velocities (the kettle's free joint has 6)
======================  =======  ==============================================

The reference implementation's block state is 25-d: these 22 entries plus three zeros it kept as a
dummy second goal; they carry no information and are dropped here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_ROBOT_AND_OBJECT = (
    ("grip_pos", 3),
    ("fingers", 2),
    ("grip_vel", 3),
    ("finger_vel", 2),
    ("object_pos", 3),
    ("object_rel_pos", 3),
    ("object_rel_vel", 3),
)
_HOOK_EXTRA = (
    ("object_rot", 3),
    ("object_ang_vel", 3),
    ("hook_pos", 3),
    ("hook_rot", 3),
    ("hook_vel", 3),
    ("hook_ang_vel", 3),
    ("hook_rel_pos", 3),
)
GOAL_DIM = 3


@dataclass(frozen=True)
class StateLayout:
    """Named slices of a flat state vector ``[..., state_dim]``.

    Example:
        >>> BLOCK_LAYOUT.slice("object_pos")
        slice(10, 13, None)
        >>> BLOCK_LAYOUT.state_dim
        22
    """

    name: str
    fields: tuple[tuple[str, int], ...]
    goal_dim: int = GOAL_DIM
    """Size of the trailing ``desired_goal`` (0: the state is the observation alone)."""

    @property
    def obs_dim(self) -> int:
        """Size of the gymnasium ``observation`` vector."""
        return sum(size for _, size in self.fields)

    @property
    def state_dim(self) -> int:
        """Size of the flat policy state (observation plus goal)."""
        return self.obs_dim + self.goal_dim

    def slice(self, field: str) -> slice:
        """The slice of ``field`` in the flat state; ``"goal"`` is the trailing goal."""
        start = 0
        for name, size in self._all_fields():
            if name == field:
                return slice(start, start + size)
            start += size
        raise KeyError(f"{self.name} layout has no field {field!r}; fields: {self.names()}")

    def names(self) -> list[str]:
        """All field names in order, ending with ``"goal"`` when the layout has one."""
        return [name for name, _ in self._all_fields()]

    def _all_fields(self) -> tuple[tuple[str, int], ...]:
        return self.fields + ((("goal", self.goal_dim),) if self.goal_dim else ())


BLOCK_LAYOUT = StateLayout("block", _ROBOT_AND_OBJECT)
"""The 22-d state of the block tasks (collection scene, Slippery Push, Table Cleanup, Pyramid Stack)."""
HOOK_LAYOUT = StateLayout("hook", _ROBOT_AND_OBJECT + _HOOK_EXTRA)
"""The 43-d state of the hook tasks (collection scene, Complex Hook): the block layout's fields, then
the block's rotation and angular velocity and the hook's position, rotation, velocities and
relative position."""
KITCHEN_LAYOUT = StateLayout(
    "kitchen", (("robot_qpos", 9), ("robot_qvel", 9), ("object_qpos", 21), ("object_qvel", 20)), goal_dim=0
)
"""The 59-d state of Franka Kitchen: the robot's joint positions and velocities, then the objects'; no goal."""


FETCH_BLOCK_OBSERVATION = (0, 1, 2, 9, 10, 20, 21, 22, 23, 24, 3, 4, 5, 6, 7, 8, 14, 15, 16)
"""Indices of a gymnasium-robotics Fetch ``observation`` ``[25]`` giving the block layout's 19
entries in order: grip_pos, fingers, grip_vel, finger_vel, object_pos, object_rel_pos, object_rel_vel."""


def fetch_block_state(obs: dict[str, np.ndarray]) -> np.ndarray:
    """The block state float32 ``[22]`` of a gymnasium-robotics Fetch observation dict: its
    :data:`FETCH_BLOCK_OBSERVATION` entries followed by ``desired_goal``."""
    return np.concatenate([obs["observation"][list(FETCH_BLOCK_OBSERVATION)], obs["desired_goal"]]).astype(np.float32)
