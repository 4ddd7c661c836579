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

The reference implementation's block state is 25-d: these 22 entries plus three zeros it kept as a
dummy second goal; they carry no information and are dropped here.
"""

from __future__ import annotations

from dataclasses import dataclass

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

    @property
    def obs_dim(self) -> int:
        """Size of the gymnasium ``observation`` vector."""
        return sum(size for _, size in self.fields)

    @property
    def state_dim(self) -> int:
        """Size of the flat policy state (observation plus goal)."""
        return self.obs_dim + GOAL_DIM

    def slice(self, field: str) -> slice:
        """The slice of ``field`` in the flat state; ``"goal"`` is the trailing goal."""
        start = 0
        for name, size in self.fields + (("goal", GOAL_DIM),):
            if name == field:
                return slice(start, start + size)
            start += size
        names = [name for name, _ in self.fields] + ["goal"]
        raise KeyError(f"{self.name} layout has no field {field!r}; fields: {names}")

    def names(self) -> list[str]:
        """All field names in order, ending with ``"goal"``."""
        return [name for name, _ in self.fields] + ["goal"]


BLOCK_LAYOUT = StateLayout("block", _ROBOT_AND_OBJECT)
HOOK_LAYOUT = StateLayout("hook", _ROBOT_AND_OBJECT + _HOOK_EXTRA)
