"""Scenes built with MuJoCo's own model editing (:class:`mujoco.MjSpec`) on the gymnasium-robotics
Fetch assets.

Every scene starts from gymnasium-robotics' ``fetch/pick_and_place.xml`` (robot with finger
actuators, table, one 5 cm block ``object0``; ``push.xml`` has no finger actuators) and is edited
here, so no XML is copied into this project. Lengths are metres and masses kilograms; MuJoCo box sizes are half-extents.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import mujoco
import numpy as np

TABLE_TOP_Z = 0.4
"""Height of every table's top surface (m)."""

BLOCK_HALF = 0.025
"""Half-edge of the red data-collection block (m): a 5 cm cube of 2 kg."""


def fetch_asset_path(name: str = "pick_and_place.xml") -> str:
    """Absolute path of a gymnasium-robotics Fetch asset."""
    import gymnasium_robotics

    root = os.path.dirname(gymnasium_robotics.__file__)
    return os.path.join(root, "envs", "assets", "fetch", name)


def _resize_table(spec: mujoco.MjSpec, centre, half_size) -> None:
    table = spec.body("table0")
    table.pos = list(centre)
    table.geoms[0].size = list(half_size)


def block_scene() -> mujoco.MjSpec:
    """The data-collection scene of the block skills: one 5 cm, 2 kg red block on an empty table.

    The table is enlarged to the reference's 0.7 x 1.1 m (centre (1.35, 0.75)), so that goals
    sampled over the whole table, the tray of Table Cleanup included, lie on it.
    """
    spec = mujoco.MjSpec.from_file(fetch_asset_path())
    _resize_table(spec, (1.35, 0.75, 0.2), (0.35, 0.55, 0.2))
    spec.geom("object0").rgba = [0.8, 0.1, 0.1, 1.0]
    spec.geom("object0").material = ""
    return spec


def set_table_friction(spec: mujoco.MjSpec, sliding: float) -> None:
    """Give the table a sliding friction of ``sliding`` in every contact it makes.

    MuJoCo mixes two geoms' friction by taking the maximum, unless one geom has a higher
    ``priority``, in which case its own friction is used. Raising the table's priority makes
    the block-table contact use exactly the table's friction, while the fingers keep theirs.
    """
    geom = spec.body("table0").geoms[0]
    geom.priority = 1
    geom.friction = [sliding, geom.friction[1], geom.friction[2]]


@dataclass(frozen=True)
class Tray:
    """A rigid tray fixed on the table: a square base plate and four walls flaring outwards.

    The walls rise ``wall_length * sin(wall_angle)`` above the base (about 5 cm with the
    defaults), higher than the 3 cm the pick-and-place controller lifts a block.
    """

    centre: tuple[float, float] = (1.40, 1.06)
    base_half: float = 0.12
    base_half_thickness: float = 0.008
    wall_length: float = 0.07
    wall_half_thickness: float = 0.006
    wall_angle: float = 0.84

    @property
    def base_top_z(self) -> float:
        return TABLE_TOP_Z + 2 * self.base_half_thickness

    @property
    def rim_z(self) -> float:
        return self.base_top_z + self.wall_length * np.sin(self.wall_angle)

    @property
    def outer_half(self) -> float:
        """Half-width of the tray's footprint, rim included."""
        return self.base_half + self.wall_length * np.cos(self.wall_angle)


def add_tray(spec: mujoco.MjSpec, tray: Tray) -> None:
    """Add ``tray`` as a static body named ``tray`` (geoms ``tray_base`` and ``tray_wall{0..3}``)."""
    cx, cy = tray.centre
    body = spec.worldbody.add_body(name="tray", pos=[cx, cy, TABLE_TOP_Z])
    colour = [0.45, 0.3, 0.15, 1.0]
    body.add_geom(
        name="tray_base",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[tray.base_half, tray.base_half, tray.base_half_thickness],
        pos=[0, 0, tray.base_half_thickness],
        rgba=colour,
    )
    half_len = tray.wall_length / 2
    radial = tray.base_half + half_len * np.cos(tray.wall_angle)
    z = tray.base_top_z - TABLE_TOP_Z + half_len * np.sin(tray.wall_angle)
    for i in range(4):
        yaw = i * np.pi / 2  # wall i faces direction (cos yaw, sin yaw)
        pos = [radial * np.cos(yaw), radial * np.sin(yaw), z]
        # Local frame: x up the slope, y along the edge. Turn by yaw about z, then tilt the
        # outer end up about the new y axis (intrinsic z-y sequence).
        quat = np.zeros(4)
        mujoco.mju_euler2Quat(quat, [yaw, -tray.wall_angle, 0.0], "zyx")
        body.add_geom(
            name=f"tray_wall{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[half_len, tray.outer_half, tray.wall_half_thickness],
            pos=pos,
            quat=quat,
            rgba=colour,
        )


def add_free_block(spec: mujoco.MjSpec, name: str, half: float, mass: float, rgba, pos) -> None:
    """Add a free cube ``name`` (geom and site of the same name, joint ``{name}:joint``)."""
    body = spec.worldbody.add_body(name=name, pos=list(pos))
    body.add_freejoint(name=f"{name}:joint")
    body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[half] * 3, mass=mass, rgba=list(rgba), condim=3)
    body.add_site(name=name, size=[0.005] * 3, rgba=[0, 0, 0, 0])


@dataclass(frozen=True)
class Hook:
    """An L-shaped hook: a bar along its local x with a head at the far end pointing to +y.

    The grasp point (site ``hook:grasp``) is ``grasp_offset`` from the bar's centre along x.
    """

    bar_half: tuple[float, float, float] = (0.4, 0.015, 0.015)
    head_half: tuple[float, float, float] = (0.015, 0.1, 0.015)
    head_pos: tuple[float, float] = (0.4, 0.085)
    grasp_offset: float = -0.25
    start: tuple[float, float] = (1.35, 0.35)
    mass: float = 0.15


HOOK_TABLE_CENTRE = (1.65, 0.75, 0.2)
HOOK_TABLE_HALF = (0.5, 0.45, 0.2)


def hook_scene(hook: Hook = Hook()) -> mujoco.MjSpec:
    """The hook scene: a longer table, the 5 cm block (``object0``) and an L-shaped ``hook``."""
    spec = block_scene()
    _resize_table(spec, HOOK_TABLE_CENTRE, HOOK_TABLE_HALF)
    floor = spec.geom("floor0")
    floor.size = [1.5, 1.2, 1.0]
    z = TABLE_TOP_Z + hook.bar_half[2]
    body = spec.worldbody.add_body(name="hook", pos=[hook.start[0], hook.start[1], z])
    body.add_freejoint(name="hook:joint")
    colour = [0.2, 0.3, 0.8, 1.0]
    box = mujoco.mjtGeom.mjGEOM_BOX
    bar_volume = np.prod(hook.bar_half)
    head_volume = np.prod(hook.head_half)
    share = bar_volume / (bar_volume + head_volume)
    body.add_geom(name="hook_bar", type=box, size=list(hook.bar_half), mass=hook.mass * share, rgba=colour)
    body.add_geom(
        name="hook_head",
        type=box,
        size=list(hook.head_half),
        pos=[hook.head_pos[0], hook.head_pos[1], 0.0],
        mass=hook.mass * (1 - share),
        rgba=colour,
    )
    body.add_site(name="hook", size=[0.005] * 3, rgba=[0, 0, 0, 0])
    body.add_site(name="hook:grasp", pos=[hook.grasp_offset, 0, 0], size=[0.01] * 3, rgba=[1, 1, 0, 0.5])
    return spec
