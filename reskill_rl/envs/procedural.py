"""Procedurally generated objects and table bumps for Complex Hook.

The reference draws meshes from another project's object set, which it does not ship; this
module generates its own "unseen" objects instead: boxes, upright cylinders, random convex
polytopes and two-part compounds (L and T shapes), with random sizes and masses, plus thin rigid
bumps scattered on the table. Everything is drawn from a :class:`numpy.random.Generator`, so a
seed fixes the scene. Lengths are metres, masses kilograms.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

OBJECT_KINDS = ("box", "cylinder", "convex", "compound_l", "compound_t")
MASS_RANGE = (0.5, 3.0)
BUMP_COUNT_RANGE = (8, 9)
BUMP_MAX_HEIGHT = 0.005


@dataclass(frozen=True)
class Part:
    """One geom of an object: MuJoCo type name, size (half-extents/radius), offset from the body."""

    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vertices: tuple[tuple[float, float, float], ...] = ()


@dataclass(frozen=True)
class ProceduralObject:
    """An object of the Complex Hook set: its parts, total mass and how high its origin rests."""

    kind: str
    parts: tuple[Part, ...]
    mass: float
    rest_height: float
    rgba: tuple[float, float, float, float] = (0.8, 0.1, 0.1, 1.0)


@dataclass(frozen=True)
class Bump:
    """A thin rigid box fixed on the table: centre xy, half-extents, yaw (rad)."""

    xy: tuple[float, float]
    half: tuple[float, float, float]
    yaw: float


@dataclass(frozen=True)
class HookScene:
    """What one Complex Hook episode is played on."""

    object: ProceduralObject
    bumps: tuple[Bump, ...] = field(default_factory=tuple)


def random_object(rng: np.random.Generator) -> ProceduralObject:
    """Draw one object; every kind's footprint stays within about 3-8 cm, so the hook can pull it."""
    kind = OBJECT_KINDS[rng.integers(len(OBJECT_KINDS))]
    mass = float(rng.uniform(*MASS_RANGE))
    rgba = (*rng.uniform(0.3, 0.95, size=3).round(3), 1.0)
    if kind == "box":
        half = tuple(float(v) for v in rng.uniform([0.015, 0.015, 0.015], [0.04, 0.04, 0.035]))
        parts, rest = (Part("box", half),), half[2]
    elif kind == "cylinder":
        radius, half_height = float(rng.uniform(0.018, 0.04)), float(rng.uniform(0.015, 0.04))
        parts, rest = (Part("cylinder", (radius, half_height)),), half_height
    elif kind == "convex":
        radii = rng.uniform([0.02, 0.02, 0.015], [0.045, 0.045, 0.035])
        directions = rng.normal(size=(14, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        vertices = directions * radii
        # Cut the hull flat at 60% of its lower radius so it stands instead of rolling.
        bottom = -0.6 * radii[2]
        vertices[:, 2] = np.maximum(vertices[:, 2], bottom)
        verts = tuple(tuple(float(c) for c in v) for v in vertices)
        parts, rest = (Part("mesh", (), vertices=verts),), float(-bottom)
    else:
        long_half = float(rng.uniform(0.03, 0.045))
        width = float(rng.uniform(0.01, 0.018))
        height = float(rng.uniform(0.015, 0.03))
        stem = Part("box", (long_half, width, height))
        if kind == "compound_l":
            arm_pos = (long_half - width, long_half / 2 + width, 0.0)
        else:
            arm_pos = (0.0, long_half / 2 + width, 0.0)
        arm = Part("box", (width, long_half / 2, height), pos=arm_pos)
        parts, rest = (stem, arm), height
    return ProceduralObject(kind=kind, parts=parts, mass=mass, rest_height=rest, rgba=rgba)


def object_set(size: int, seed: int) -> tuple[ProceduralObject, ...]:
    """The held-out set of ``size`` objects that Complex Hook draws from, fixed by ``seed``."""
    rng = np.random.default_rng(seed)
    return tuple(random_object(rng) for _ in range(size))


def random_bumps(rng: np.random.Generator, x_range, y_range) -> tuple[Bump, ...]:
    """8-9 bumps, each at most 5 mm high and a few cm wide, uniform over the given table area."""
    count = int(rng.integers(BUMP_COUNT_RANGE[0], BUMP_COUNT_RANGE[1] + 1))
    bumps = []
    for _ in range(count):
        xy = (float(rng.uniform(*x_range)), float(rng.uniform(*y_range)))
        half = (
            float(rng.uniform(0.005, 0.04)),
            float(rng.uniform(0.005, 0.02)),
            float(rng.uniform(0.001, BUMP_MAX_HEIGHT / 2)),
        )
        bumps.append(Bump(xy=xy, half=half, yaw=float(rng.uniform(0, np.pi))))
    return tuple(bumps)


_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "mesh": mujoco.mjtGeom.mjGEOM_MESH,
}


def add_scene(spec: mujoco.MjSpec, scene: HookScene) -> None:
    """Replace the block ``object0`` of a hook scene by ``scene.object`` and add ``scene.bumps``.

    The object keeps the name ``object0`` (body, site and joint ``object0:joint``), so the
    observation code is the same for every object. Its geoms are ``object0``, ``object0_1``...
    """
    body = spec.body("object0")
    for geom in list(body.geoms):
        spec.delete(geom)
    obj = scene.object
    volumes = np.array([_volume(part) for part in obj.parts])
    for i, part in enumerate(obj.parts):
        name = "object0" if i == 0 else f"object0_{i}"
        geom_kwargs = dict(
            name=name,
            type=_GEOM_TYPES[part.kind],
            pos=list(part.pos),
            mass=float(obj.mass * volumes[i] / volumes.sum()),
            rgba=list(obj.rgba),
            condim=3,
        )
        if part.kind == "mesh":
            mesh_name = f"{name}_mesh"
            spec.add_mesh(name=mesh_name, uservert=np.asarray(part.vertices).ravel().tolist())
            geom_kwargs["meshname"] = mesh_name
        else:
            geom_kwargs["size"] = list(part.size) + [0.0] * (3 - len(part.size))
        body.add_geom(**geom_kwargs)
    table = spec.body("table0")
    table_half_z = table.geoms[0].size[2]
    for i, bump in enumerate(scene.bumps):
        quat = np.zeros(4)
        mujoco.mju_euler2Quat(quat, [0.0, 0.0, bump.yaw], "xyz")
        table.add_geom(
            name=f"bump{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(bump.half),
            pos=[bump.xy[0] - table.pos[0], bump.xy[1] - table.pos[1], table_half_z + bump.half[2]],
            quat=quat,
            rgba=[0.5, 0.5, 0.5, 1.0],
        )


def _volume(part: Part) -> float:
    if part.kind == "box":
        return float(8 * np.prod(part.size))
    if part.kind == "cylinder":
        return float(np.pi * part.size[0] ** 2 * 2 * part.size[1])
    spread = np.ptp(np.asarray(part.vertices), axis=0)  # bounding box: only the ratio matters here
    return float(np.prod(spread))
