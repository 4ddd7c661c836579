"""The data-collection envs and the four downstream tasks of ReSkill (appendix B and E).

All share the block layout of :mod:`reskill_rl.envs.layout` (hook tasks extend it), so one skill
model serves Slippery Push, Table Cleanup and Pyramid Stack. Each class docstring states its
success test; the reward is 1 on exactly the steps where it holds.
"""

from __future__ import annotations

from typing import ClassVar

import mujoco
import numpy as np

from reskill_rl.envs import procedural
from reskill_rl.envs.fetch_base import FetchTaskEnv
from reskill_rl.envs.layout import HOOK_LAYOUT
from reskill_rl.envs.params import Choice, Param
from reskill_rl.envs.scene import (
    BLOCK_HALF,
    TABLE_TOP_Z,
    Hook,
    Tray,
    add_free_block,
    add_tray,
    block_scene,
    hook_scene,
    set_table_friction,
)

BLOCK_REST_Z = TABLE_TOP_Z + BLOCK_HALF


def success_radius(default: float, doc: str = "success radius (m), 3-D") -> Param:
    """A task parameter for a success radius in metres, in (0, 0.5]."""
    return Param(default, 0.0, 0.5, low_open=True, doc=doc)


REWARD_STYLE = Choice(
    "sparse",
    ("sparse", "reference"),
    doc="sparse: 1 exactly where the success test holds (the paper); reference: the reference code's shaped reward",
)


PYRAMID_REWARD_STYLE = Choice(
    "sparse",
    ("sparse", "reference", "staged", "potential"),
    doc=REWARD_STYLE.doc + "; staged: the reference's stages, its top one replaced by the success test; "
    "potential: sparse plus the first stage as a shaping potential (gamma * phi(s') - phi(s))",
)


def lift_away_bonus(grip_z: float) -> float:
    """The reference's Table Cleanup reward once the block is in: ``clip(exp(10 grip_z - 5), 0, 1)``
    (``grip_z`` in m, world frame; 0.37 with the gripper at the table's height, 1 from 0.5 m up)."""
    return float(np.clip(np.exp(10.0 * grip_z - 5.0), 0.0, 1.0))


class BlockEnv(FetchTaskEnv):
    """Shared start of the block tasks: the block within 15 cm of the gripper's start, on the table,
    at least 10 cm from the gripper and 5 cm from the goal (the reference's rule)."""

    object_range: ClassVar[float] = 0.15

    def _build_spec(self) -> mujoco.MjSpec:
        return block_scene()

    def _place_objects(self, goal: np.ndarray) -> None:
        start = self.initial_gripper_xpos[:2]
        xy = self.sample_xy(start, self.object_range, [(start, 0.1), (goal, 0.05)] + self._keep_block_away())
        self.set_free_joint("object0:joint", [xy[0], xy[1], BLOCK_REST_Z])

    def _keep_block_away(self) -> list[tuple[np.ndarray, float]]:
        """Further (point, distance) constraints on the block's start."""
        return []

    def block_distance(self) -> float:
        """3-D distance (m) from the block to the goal."""
        return float(np.linalg.norm(self.site_pos(self._object_site) - self.goal))


class FetchBlockSkillsEnv(BlockEnv):
    """Data collection for the block skills: one 5 cm block on an empty table, random block and goal.

    Goal: 15 cm around the gripper's start in x, 50 cm in y (the reference adds U(-0.35, 0.35)
    to y), on the table surface, so goals cover the whole table, the tray's area included.

    Success: the block's centre is within ``distance_threshold`` (default 4 cm, 3-D) of the goal.
    """

    horizon = 50
    summary = "data collection: one 5 cm block, random block and goal on an empty table"
    params = {**FetchTaskEnv.params, "distance_threshold": success_radius(0.04)}

    def _draw_goal(self) -> np.ndarray:
        goal = self.initial_gripper_xpos[:3] + self.np_random.uniform(-0.15, 0.15, size=3)
        goal[1] += self.np_random.uniform(-0.35, 0.35)
        goal[2] = BLOCK_REST_Z
        return goal

    def _success(self) -> bool:
        return self.block_distance() < self.distance_threshold


class SlipperyPushEnv(BlockEnv):
    """Push the block to a fixed goal on a table of much lower friction, the gripper held closed.

    Physics change: the table's sliding friction is ``friction`` (default 0.25, against 1.0 in the
    collection scene), and the table's contact priority makes every contact with it use exactly
    that value. The fingers are held shut and the gripper command is ignored.

    Goal: fixed at (1.3162, 0.7075, 0.4245), the reference's.

    Success: the block's centre is within ``distance_threshold`` (default 4 cm, 3-D) of the goal.
    """

    horizon = 100
    summary = "table friction 0.25 (was 1.0), gripper held closed, fixed goal"
    block_gripper = True
    params = {
        **FetchTaskEnv.params,
        "distance_threshold": success_radius(0.04),
        "friction": Param(0.25, 0.0, 1.0, low_open=True, doc="table sliding friction"),
    }
    GOAL = (1.3162, 0.7075, BLOCK_REST_Z)

    def _build_spec(self) -> mujoco.MjSpec:
        spec = block_scene()
        set_table_friction(spec, self.config["friction"])
        return spec

    def _draw_goal(self) -> np.ndarray:
        return np.array(self.GOAL)

    def _success(self) -> bool:
        return self.block_distance() < self.distance_threshold


class TableCleanupEnv(BlockEnv):
    """Put the block into a rigid tray that was not in the collection scene.

    Physics change: a static tray (``scene.Tray``: 24 cm base plate at (1.40, 1.06), walls
    flaring out to a rim about 5 cm above the base, higher than the 3 cm the pick-and-place
    controller lifts) is fixed on the table. The block starts clear of the tray's footprint.

    Goal: the centre of the tray, resting on its base (``desired_goal``).

    Success: the block's centre lies over the base plate (|dx|, |dy| < 12 cm from the goal), below
    the rim, and no finger touches the block (it was placed, not held).

    Reward: ``reward_style="sparse"`` (default, the paper's) is 1 exactly on success steps.
    ``"reference"`` is the reference code's (``docs/reference_differences.md`` section 2):
    where the block rests on the tray's base, within 10 cm of its centre in x and y, held or not,
    the reward is :func:`lift_away_bonus` of the gripper's height, else 0. The success test, and
    so the evaluation, are the same under both.
    """

    horizon = 50
    summary = "a rigid tray (rim 5 cm high) on the table; the goal is inside it"
    params = {**FetchTaskEnv.params, "reward_style": REWARD_STYLE}
    tray = Tray()
    REFERENCE_REWARD_HALF = 0.10
    """Half-size (m) of the square around the tray's centre where the reference rewards the block."""

    def _build_spec(self) -> mujoco.MjSpec:
        spec = block_scene()
        add_tray(spec, self.tray)
        return spec

    def _use_model(self, model: mujoco.MjModel) -> None:
        super()._use_model(model)
        self._block_geoms = self.geom_ids("object0")
        self._tray_base = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "tray_base")}

    def _reference_reward(self) -> float:
        block = self.site_pos(self._object_site)
        near = np.all(np.abs(block[:2] - np.array(self.tray.centre)) < self.REFERENCE_REWARD_HALF)
        if near and self.touching(self._block_geoms, self._tray_base):
            return lift_away_bonus(self.site_pos(self._grip_site)[2])
        return 0.0

    def _keep_block_away(self) -> list[tuple[np.ndarray, float]]:
        # The footprint's circumscribed circle plus the block's diagonal keeps the block off the rim.
        return [(np.array(self.tray.centre), self.tray.outer_half * np.sqrt(2) + 2 * BLOCK_HALF)]

    def _draw_goal(self) -> np.ndarray:
        return np.array([*self.tray.centre, self.tray.base_top_z + BLOCK_HALF])

    def _success(self) -> bool:
        inside = bool(self.compute_reward(self.site_pos(self._object_site), self.goal, None))
        return inside and not self.touches_fingers(self._block_geoms)

    def compute_reward(self, achieved_goal, desired_goal, info):
        """1 where the block lies inside the tray (over its base, below its rim), vectorised; the
        env's reward also needs the block released, which goal relabelling cannot see."""
        achieved_goal, desired_goal = np.asarray(achieved_goal), np.asarray(desired_goal)
        over_base = np.all(np.abs(achieved_goal[..., :2] - desired_goal[..., :2]) < self.tray.base_half, axis=-1)
        return (over_base & (achieved_goal[..., 2] < self.tray.rim_z)).astype(np.float32)


class PyramidStackEnv(BlockEnv):
    """Balance the small red block (5 cm, 2 kg) on a larger blue block (7 cm, 10 kg).

    Physics change: a second free block ``object1``, 7 cm tall, more than the 3 cm the
    collection controllers lift. Both blocks start within 10 cm of the gripper's start, at least
    10 cm apart.

    Observation: as the reference does, ``desired_goal`` is the blue block's current position, so
    the blue block sits in the state slot where the goal sat in the collection data and
    "move the block to the goal" skills carry the red block towards it. ``achieved_goal`` is the
    red block's position.

    Success: the red block's centre is within ``distance_threshold`` (default 3 cm, in xy) of the
    blue block's, its height is within 1 cm of resting on the blue top face, and no finger
    touches it (it is balanced, not held).

    Reward: ``reward_style="sparse"`` (default, the paper's) is 1 exactly on success steps.
    ``"reference"`` is the reference code's: 0.75 where the red block is within 8 cm (xy) of the
    blue one at the height of resting on it (within 3 mm), held or not; 1 where it also touches
    the blue block and is within 4 cm; else 0. Its top stage does not need the block released,
    and a policy trained on it learns to hold the block there (at 572k env steps, all of 50
    episodes ended with the block on the blue one, held; ``docs/agent.md``). ``"staged"`` keeps
    the reference's first stage at :attr:`STAGE_REWARD` and pays 1 on success steps, so
    releasing pays wherever it succeeds more often than half the time. ``"potential"`` is the
    sparse reward plus potential-based shaping (Ng, Harada and Russell, 1999) with that first
    stage as the potential, ``phi(s) = STAGE_REWARD`` there, else 0: each step adds
    ``potential_gamma * phi(s') - phi(s)``. Reaching the stage pays about 0.5 once, staying
    costs ``(1 - gamma) * 0.5`` a step and leaving it 0.5 once, so the optimal policies are the
    sparse task's (the shaping telescopes) and a failed release loses 0.5, not the 0.5 a step
    that ``"staged"`` stops paying: there the held block is a safe plateau, and releasing pays
    only where it stacks more often than half the time; here it pays wherever it ever stacks.
    The success test is the same under all four.
    """

    horizon = 50
    summary = "a second, 7 cm blue block to stack on; goal slot = blue block position"
    object_range = 0.10
    params = {
        **FetchTaskEnv.params,
        "distance_threshold": success_radius(0.03, "success radius (m), in xy"),
        "reward_style": PYRAMID_REWARD_STYLE,
        "potential_gamma": Param(0.99, 0.0, 1.0, doc="discount of the 'potential' shaping: the agent's per-step gamma"),
    }
    FIRST_STAGE_RADIUS = 0.08
    """xy radius (m) of the reference's first reward stage around the blue block's centre."""
    STAGE_REWARD = 0.5
    """``"staged"`` reward (per step) for the red block at resting height on the blue one, within
    8 cm, held or not, short of success. Below 1 by enough that opening the gripper pays when it
    stacks the block in more than half the tries ("keep still, open" stacks 66-90% of held
    states, ``benchmarks/pyramid_release.py``); the reference's 0.75 would need 75%."""
    BLUE_HALF = 0.035
    BLUE_MASS = 10.0
    extra_joints = {"object1:joint": [1.25, 0.85, 0.435, 1.0, 0.0, 0.0, 0.0]}

    def _build_spec(self) -> mujoco.MjSpec:
        spec = block_scene()
        add_free_block(
            spec,
            "object1",
            self.BLUE_HALF,
            self.BLUE_MASS,
            (0.1, 0.2, 0.8, 1.0),
            (1.25, 0.85, TABLE_TOP_Z + self.BLUE_HALF),
        )
        return spec

    def _use_model(self, model: mujoco.MjModel) -> None:
        super()._use_model(model)
        self._blue_site = self._site_id("object1")
        self._red_geoms = self.geom_ids("object0")
        self._blue_geoms = self.geom_ids("object1")

    def _offset_on_blue(self) -> float:
        """The red block's xy distance (m) from the blue block's centre where it is at the height
        of resting on it (within 3 mm, the reference's band), else infinity."""
        red, blue = self.site_pos(self._object_site), self.site_pos(self._blue_site)
        on_top = abs(red[2] - (blue[2] + self.BLUE_HALF + BLOCK_HALF)) < 0.003
        return float(np.linalg.norm(red[:2] - blue[:2])) if on_top else np.inf

    def _reference_reward(self) -> float:
        offset = self._offset_on_blue()
        if offset < 0.04 and self.touching(self._red_geoms, self._blue_geoms):
            return 1.0
        return 0.75 if offset < self.FIRST_STAGE_RADIUS else 0.0

    def _first_stage(self) -> float:
        """``STAGE_REWARD`` where the red block is at resting height on the blue one, within
        :attr:`FIRST_STAGE_RADIUS`, held or not; else 0."""
        return self.STAGE_REWARD if self._offset_on_blue() < self.FIRST_STAGE_RADIUS else 0.0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = super().reset(seed=seed, options=options)
        self._potential = self._first_stage()  # phi(s_0) of the "potential" shaping
        return obs, info

    def _shaped_reward(self, success: bool) -> float:
        if self.reward_style == "reference":
            return self._reference_reward()
        if self.reward_style == "potential":
            potential, self._potential = self._potential, self._first_stage()
            return float(success) + self.potential_gamma * self._potential - potential
        return 1.0 if success else self._first_stage()

    def _draw_goal(self) -> np.ndarray:
        start = self.initial_gripper_xpos[:2]
        xy = self.sample_xy(start, self.object_range, [(start, 0.1)])
        return np.array([xy[0], xy[1], TABLE_TOP_Z + self.BLUE_HALF])

    def _place_objects(self, goal: np.ndarray) -> None:
        self.set_free_joint("object1:joint", goal)
        start = self.initial_gripper_xpos[:2]
        xy = self.sample_xy(start, self.object_range, [(start, 0.1), (goal, 0.1)])
        self.set_free_joint("object0:joint", [xy[0], xy[1], BLOCK_REST_Z])

    def _step_callback(self) -> None:
        super()._step_callback()
        self.goal = self.site_pos(self._blue_site)

    def _success(self) -> bool:
        red, blue = self.site_pos(self._object_site), self.site_pos(self._blue_site)
        centred = np.linalg.norm(red[:2] - blue[:2]) < self.distance_threshold
        return bool(centred and self._rests_on_blue(red, blue)) and not self.touches_fingers(self._red_geoms)

    def _rests_on_blue(self, red: np.ndarray, blue: np.ndarray) -> bool:
        """The red block's centre is within 1 cm of its height resting on the blue top face."""
        return abs(red[2] - (blue[2] + self.BLUE_HALF + BLOCK_HALF)) < 0.01

    def outcome(self) -> str:
        """Where the red block ended: ``"stacked"`` (success), ``"on the blue block, held"``,
        ``"on the blue block, off centre"`` (at resting height on it, beyond the success radius),
        ``"held in the air"``, ``"held on the table"``, ``"on the table"`` or ``"elsewhere"``
        (e.g. leaning on the blue block)."""
        if self._success():
            return "stacked"
        red, blue = self.site_pos(self._object_site), self.site_pos(self._blue_site)
        held = self.touches_fingers(self._red_geoms)
        if self._rests_on_blue(red, blue):
            return "on the blue block, held" if held else "on the blue block, off centre"
        if held:
            return "held on the table" if red[2] < BLOCK_REST_Z + 0.005 else "held in the air"
        return "on the table" if abs(red[2] - BLOCK_REST_Z) < 0.005 else "elsewhere"


class HookEnv(FetchTaskEnv):
    """Shared pieces of the hook tasks: a longer table, an L-shaped hook and an object out of reach.

    The hook starts at (1.35, 0.35), its bar along x, its grasp point 25 cm behind the bar's centre
    and over the table's edge. The object starts at x = 1.8 + U(-0.05, 0.10),
    y = 0.75 + U(-0.05, 0.05), beyond the arm's reach; the goal is fixed at (1.65, 0.75).

    Success: the object's centre is within ``distance_threshold`` (default 5 cm) of the goal in
    xy (objects of different heights rest at different z).
    """

    layout = HOOK_LAYOUT
    horizon = 100
    params = {**FetchTaskEnv.params, "distance_threshold": success_radius(0.05, "success radius (m), in xy")}
    hook = Hook()
    camera = {"distance": 1.5, "azimuth": 180.0, "elevation": -45.0, "lookat": np.array([1.5, 0.6, 0.42])}
    """Wider than the block tasks': the hook, the object and the goal span 0.8 m of the table."""
    GOAL_XY = (1.65, 0.75)
    extra_joints = {"hook:joint": [1.35, 0.35, TABLE_TOP_Z + 0.015, 1.0, 0.0, 0.0, 0.0]}

    def _build_spec(self) -> mujoco.MjSpec:
        return hook_scene(self.hook)

    def _use_model(self, model: mujoco.MjModel) -> None:
        super()._use_model(model)
        self._hook_site = self._site_id("hook")
        self._hook_grasp_site = self._site_id("hook:grasp")
        self._euler_sites = [self._object_site, self._hook_site]

    def _object_rest_z(self) -> float:
        return BLOCK_REST_Z

    def _draw_goal(self) -> np.ndarray:
        return np.array([*self.GOAL_XY, self._object_rest_z()])

    def _place_objects(self, goal: np.ndarray) -> None:
        hook_z = TABLE_TOP_Z + self.hook.bar_half[2]
        self.set_free_joint("hook:joint", [*self.hook.start, hook_z])
        x = 1.8 + self.np_random.uniform(-0.05, 0.10)
        y = 0.75 + self.np_random.uniform(-0.05, 0.05)
        self.set_free_joint("object0:joint", [x, y, self._object_rest_z()])

    def _extra_observation(self, grip_pos: np.ndarray, object_ang_vel: np.ndarray) -> list[np.ndarray]:
        hook_pos = self.site_pos(self._hook_site)
        hook_vel, hook_ang_vel = self.site_velocity(self._hook_site)
        object_euler, hook_euler = self.site_eulers(self._euler_sites)
        return [
            object_euler,
            object_ang_vel,
            hook_pos,
            hook_euler,
            hook_vel,
            hook_ang_vel,
            hook_pos - grip_pos,
        ]

    def hook_grasp_pos(self) -> np.ndarray:
        """World position of the hook's grasp point (m)."""
        return self.site_pos(self._hook_grasp_site)

    def _success(self) -> bool:
        distance = np.linalg.norm(self.site_pos(self._object_site)[:2] - self.goal[:2])
        return bool(distance < self.distance_threshold)


class FetchHookSkillsEnv(HookEnv):
    """Data collection for the hook skills: the 5 cm block out of reach and an L-shaped hook.

    Success: as :class:`HookEnv` (block within 5 cm of the goal in xy).
    """

    summary = "data collection: a 5 cm block out of reach and an L-shaped hook"


class ComplexHookEnv(HookEnv):
    """The hook task with unseen objects and random rigid bumps on the table.

    Physics change: each reset draws, from the env's seeded RNG, one object of a procedurally
    generated held-out set (:mod:`reskill_rl.envs.procedural`: boxes, cylinders, convex
    polytopes, L and T compounds of 0.5-3 kg; the set has ``object_set_size`` objects fixed by
    ``object_set_seed``) and 8-9 thin boxes at most 5 mm high, fixed on the table between the
    hook and the goal. The scene is recompiled with MjSpec at every reset (about 15 ms), so the
    same seed gives the same sequence of scenes and different seeds different ones.

    Success: as :class:`HookEnv` (object centre within 5 cm of the goal in xy).
    """

    summary = "random unseen objects (set of 50) and 8-9 rigid bumps (<= 5 mm) on the table"
    params = {
        **HookEnv.params,
        "object_set_size": Param(50, 1, 10_000, integer=True, doc="objects in the held-out set"),
        "object_set_seed": Param(0, 0, 2**31 - 1, integer=True, doc="seed that generates the set"),
    }
    BUMP_AREA = ((1.45, 2.0), (0.45, 1.05))

    def __init__(self, *args, **kwargs):
        self._scene: procedural.HookScene | None = None
        super().__init__(*args, **kwargs)

    @property
    def scene(self) -> procedural.HookScene:
        """The scene of the current episode."""
        return self._scene

    def _build_spec(self) -> mujoco.MjSpec:
        if self._scene is None:  # before the first reset: the set's first object, no bumps
            self._objects = procedural.object_set(self.config["object_set_size"], self.config["object_set_seed"])
            self._scene = procedural.HookScene(self._objects[0])
        spec = hook_scene(self.hook)
        procedural.add_scene(spec, self._scene)
        return spec

    def _reset_sim(self) -> bool:
        choice = int(self.np_random.integers(len(self._objects)))
        bumps = procedural.random_bumps(self.np_random, *self.BUMP_AREA)
        self._scene = procedural.HookScene(self._objects[choice], bumps)
        self._use_model(self._build_spec().compile())
        if self.mujoco_renderer is not None:  # the renderer holds the old model
            from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

            self.mujoco_renderer.close()
            self.mujoco_renderer = MujocoRenderer(self.model, self.data, self.camera, self.width, self.height)
        return super()._reset_sim()

    def _object_rest_z(self) -> float:
        return TABLE_TOP_Z + self._scene.object.rest_height + procedural.BUMP_MAX_HEIGHT
