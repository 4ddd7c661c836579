"""The base of every reskill task: gymnasium-robotics' Fetch env on a scene built with MjSpec.

Why a subclass of :class:`gymnasium_robotics.envs.fetch.MujocoFetchEnv` rather than a new env:
the robot, its mocap end-effector control (action ``[dx, dy, dz, gripper]`` in ``[-1, 1]``,
0.05 m per unit), the settling at start and the rendering are gymnasium-robotics' own. This
class changes only what ReSkill's tasks change: the scene (built by :meth:`_build_spec`), the
observation layout (:mod:`reskill_rl.envs.layout`), object placement, the goal, and a sparse
reward that is 1 exactly when the task's success test holds. Its ``step`` is the parent's written
out with ids resolved at model load (the parent looks names up on every step), to the same bits.
"""

from __future__ import annotations

import os
from typing import Any, ClassVar

import mujoco
import numpy as np
from gymnasium_robotics.envs.fetch import MujocoFetchEnv
from gymnasium_robotics.utils import rotations

from reskill_rl import keys
from reskill_rl.envs.layout import BLOCK_LAYOUT, StateLayout
from reskill_rl.envs.params import Param, resolve
from reskill_rl.envs.scene import fetch_asset_path

TABLE_CAMERA = {"distance": 1.1, "azimuth": 180.0, "elevation": -40.0, "lookat": np.array([1.3, 0.75, 0.42])}
"""The free camera of ``render()``: from the far side of the table, close enough that a 5 cm block
is about 25 px wide in a 480 px frame (gymnasium-robotics' Fetch default, 2.5 m away with the whole
robot in view, left it a few pixels wide)."""

FINGER_JOINTS = ("robot0:r_gripper_finger_joint", "robot0:l_gripper_finger_joint")
FINGER_GEOMS = ("robot0:r_gripper_finger_link", "robot0:l_gripper_finger_link")
INITIAL_ROBOT_QPOS = {"robot0:slide0": 0.405, "robot0:slide1": 0.48, "robot0:slide2": 0.0}
TIMESTEP = 0.002
"""MuJoCo timestep of the Fetch assets (s); one env step is ``n_substeps`` of them."""
INSTABILITY_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)
"""MuJoCo's warnings of a simulation gone bad (NaN, inf or > 1e10 in qpos, qvel or qacc); on each,
MuJoCo resets the state to the model's rest pose and carries on, so the state jumps."""
_WARNING_SLICE = slice(int(INSTABILITY_WARNINGS[0]), int(INSTABILITY_WARNINGS[-1]) + 1)
assert [int(w) for w in INSTABILITY_WARNINGS] == list(
    range(_WARNING_SLICE.start, _WARNING_SLICE.stop)
)  # one slice reads them
FIXED_GRIPPER_QUAT = np.array([1.0, 0.0, 1.0, 0.0])
"""What gymnasium-robotics' Fetch adds to the mocap quaternion each step (it keeps the gripper
pointing down)."""
MAX_STATE = 1e3
"""Largest ``|qpos|`` (m, rad) and ``|qvel|`` (m/s, rad/s) a sane scene reaches; beyond, it blew up."""


def _weld_mocap_body(model: mujoco.MjModel, eq: int) -> tuple[int, int]:
    """(mocap id, welded body id) of weld constraint ``eq``, read as gymnasium-robotics'
    ``reset_mocap2body_xpos`` reads them; ``ValueError`` if neither side is a mocap body."""
    obj1, obj2 = int(model.eq_obj1id[eq]), int(model.eq_obj2id[eq])
    if model.body_mocapid[obj1] != -1:
        return int(model.body_mocapid[obj1]), obj2
    if model.body_mocapid[obj2] == -1:
        raise ValueError(f"weld constraint {eq} joins no mocap body; the Fetch action needs the gripper welded to one")
    return int(model.body_mocapid[obj2]), obj1


class FetchTaskEnv(MujocoFetchEnv):
    """A Fetch task with a sparse success reward and the project's state layout.

    Subclasses set the class attributes and implement :meth:`_build_spec`, :meth:`_place_objects`,
    :meth:`_draw_goal` and :meth:`_success`.

    Keyword overrides are the names in :attr:`params`; each is validated, and a bad one is a
    ``ValueError`` that names it and its allowed range. ``reward`` is ``1.0`` on exactly the
    steps where ``info["is_success"]`` is ``True`` and ``0.0`` otherwise; episodes never
    terminate, they are truncated by the registered time limit.
    """

    layout: ClassVar[StateLayout] = BLOCK_LAYOUT
    horizon: ClassVar[int] = 50
    summary: ClassVar[str] = ""
    block_gripper: ClassVar[bool] = False
    params: ClassVar[dict[str, Param]] = {
        "n_substeps": Param(20, 1, 200, integer=True, doc="MuJoCo steps of 2 ms per env step"),
    }
    camera: ClassVar[dict[str, Any]] = TABLE_CAMERA
    """``render()``'s free camera (MuJoCo ``distance`` m, ``azimuth``/``elevation`` deg, ``lookat``)."""
    extra_joints: ClassVar[dict[str, list[float]]] = {}
    """Initial qpos of the scene's free joints besides the block's (name -> 7 values)."""

    def __init__(self, render_mode: str | None = None, width: int = 480, height: int = 480, **overrides: Any):
        self.config = resolve(self.params, overrides, type(self).__name__)
        for name, value in self.config.items():
            setattr(self, name, value)
        self._sparse_reward = self.config.get("reward_style", "sparse") == "sparse"
        if render_mode == "rgb_array":
            os.environ.setdefault("MUJOCO_GL", "egl")  # read when the first offscreen context is made
        n_substeps = self.config["n_substeps"]
        # BaseRobotEnv asserts render_fps == 1 / dt; keep it true for any n_substeps.
        self.metadata = {**self.metadata, "render_fps": int(np.round(1.0 / (TIMESTEP * n_substeps)))}
        initial_qpos = {**INITIAL_ROBOT_QPOS, "object0:joint": [1.25, 0.53, 0.4, 1.0, 0.0, 0.0, 0.0]}
        initial_qpos.update(self.extra_joints)
        super().__init__(
            model_path=fetch_asset_path(),  # checked to exist; the model itself is built by _build_spec
            n_substeps=n_substeps,
            gripper_extra_height=0.2,
            block_gripper=self.block_gripper,
            has_object=True,
            target_in_the_air=False,
            target_offset=0.0,
            obj_range=0.15,
            target_range=0.15,
            distance_threshold=self.config.get("distance_threshold", 0.0),
            initial_qpos=initial_qpos,
            reward_type="sparse",
            render_mode=render_mode,
            width=width,
            height=height,
            default_camera_config=self.camera,
        )

    # ---- scene -------------------------------------------------------------------------------
    def _build_spec(self) -> mujoco.MjSpec:
        """The task's scene as an editable spec."""
        raise NotImplementedError

    def _initialize_simulation(self) -> None:
        self._use_model(self._build_spec().compile())
        self._env_setup(initial_qpos=self.initial_qpos)
        self.initial_time = self.data.time
        self.initial_qpos = np.copy(self.data.qpos)
        self.initial_qvel = np.copy(self.data.qvel)

    def _use_model(self, model: mujoco.MjModel) -> None:
        """Adopt a compiled model: new data, name tables and the ids the observation reads."""
        self.model = model
        self.data = mujoco.MjData(model)
        self._model_names = self._utils.MujocoModelNames(model)
        model.vis.global_.offwidth = self.width
        model.vis.global_.offheight = self.height
        self._utils.reset_mocap_welds(model, self.data)  # a fresh model has the XML's weld pose
        self._grip_site = self._site_id("robot0:grip")
        self._object_site = self._site_id("object0")
        joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in FINGER_JOINTS]
        self._finger_qpos = np.array([model.jnt_qposadr[j] for j in joint_ids])
        self._finger_dofs = np.array([model.jnt_dofadr[j] for j in joint_ids])
        self._finger_geoms = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in FINGER_GEOMS}
        self._velocity = np.zeros(6)
        self._dt = model.opt.timestep * self.n_substeps
        # What gymnasium-robotics' mocap_set_action and ctrl_set_action look up on every step:
        # (mocap id, welded body id) of each weld, in the model's order, and each actuator's
        # qpos address where it is a position actuator (bias type not none), else None.
        self._mocap_welds = [
            _weld_mocap_body(model, i) for i in range(model.neq) if model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD
        ]
        self._ctrl_qpos = [
            None if model.actuator_biastype[i] == 0 else int(model.jnt_qposadr[model.actuator_trnid[i, 0]])
            for i in range(model.nu)
        ]

    def _site_id(self, name: str) -> int:
        site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name)
        if site < 0:
            raise KeyError(f"{type(self).__name__}: the scene has no site {name!r}")
        return site

    # ---- state read-out ----------------------------------------------------------------------
    def site_pos(self, site: int) -> np.ndarray:
        """World position of site ``site`` (m), a copy."""
        return self.data.site_xpos[site].copy()

    def site_velocity(self, site: int) -> tuple[np.ndarray, np.ndarray]:
        """World-frame (linear, angular) velocity of a site, in m and rad per env step."""
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, site, self._velocity, 0)
        return self._velocity[3:] * self._dt, self._velocity[:3] * self._dt

    def site_eulers(self, sites: list[int]) -> np.ndarray:
        """Orientations of sites as xyz Euler angles ``[len(sites), 3]`` (rad), in one vectorised
        ``mat2euler`` call (per site, its fixed cost was about 15 us)."""
        return rotations.mat2euler(self.data.site_xmat[sites].reshape(-1, 3, 3))

    def touches_fingers(self, geoms: set[int]) -> bool:
        """Whether any geom in ``geoms`` is in contact with a gripper finger."""
        return self.touching(geoms, self._finger_geoms)

    def touching(self, geoms: set[int], others: set[int]) -> bool:
        """Whether any geom in ``geoms`` is in contact with any geom in ``others``."""
        contacts = self.data.contact
        for g1, g2 in zip(contacts.geom1, contacts.geom2, strict=True):
            if (g1 in geoms and g2 in others) or (g2 in geoms and g1 in others):
                return True
        return False

    def geom_ids(self, body: str) -> set[int]:
        """Ids of all geoms of body ``body``."""
        body_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        return set(np.flatnonzero(self.model.geom_bodyid == body_id).tolist())

    def _get_obs(self) -> dict[str, np.ndarray]:
        grip_pos = self.site_pos(self._grip_site)
        grip_vel, _ = self.site_velocity(self._grip_site)
        object_pos = self.site_pos(self._object_site)
        object_vel, object_ang_vel = self.site_velocity(self._object_site)
        observation = np.concatenate(
            [
                grip_pos,
                self.data.qpos[self._finger_qpos],
                grip_vel,
                self.data.qvel[self._finger_dofs] * self._dt,
                object_pos,
                object_pos - grip_pos,
                object_vel - grip_vel,
                *self._extra_observation(grip_pos, object_ang_vel),
            ]
        )
        return {
            "observation": observation,
            "achieved_goal": object_pos,
            "desired_goal": np.asarray(self.goal, dtype=np.float64).copy(),
        }

    def _extra_observation(self, grip_pos: np.ndarray, object_ang_vel: np.ndarray) -> list[np.ndarray]:
        """Entries after the 19 robot-and-object ones (see the layout); none for block tasks."""
        return []

    # ---- reset -------------------------------------------------------------------------------
    def _reset_sim(self) -> bool:
        mujoco.mj_resetData(self.model, self.data)
        self.data.time = self.initial_time
        self.data.qpos[:] = self.initial_qpos
        self.data.qvel[:] = self.initial_qvel
        # The goal is drawn before the objects so that they can be placed away from it.
        self._next_goal = self._draw_goal()
        self._place_objects(self._next_goal)
        mujoco.mj_forward(self.model, self.data)
        return True

    def _sample_goal(self) -> np.ndarray:
        return self._next_goal.copy()

    def _draw_goal(self) -> np.ndarray:
        """The episode's goal ``[3]`` (m), drawn from ``self.np_random``."""
        raise NotImplementedError

    def _place_objects(self, goal: np.ndarray) -> None:
        """Put the scene's objects at their start poses, drawn from ``self.np_random``."""
        raise NotImplementedError

    def set_free_joint(self, joint: str, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
        """Set a free joint's position ``[3]`` and orientation ``[4]`` and zero its velocity."""
        joint_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        adr, dof = self.model.jnt_qposadr[joint_id], self.model.jnt_dofadr[joint_id]
        self.data.qpos[adr : adr + 3] = pos
        self.data.qpos[adr + 3 : adr + 7] = quat
        self.data.qvel[dof : dof + 6] = 0.0

    def sample_xy(self, centre, half_range, keep_away: list[tuple[np.ndarray, float]]) -> np.ndarray:
        """A point uniform in ``centre +- half_range`` at least the given distance from each point.

        Args:
            centre: ``[2]`` (m). half_range: scalar or ``[2]`` (m).
            keep_away: ``(point [2], min_distance)`` pairs.
        """
        centre = np.asarray(centre, dtype=np.float64)
        for _ in range(1000):
            xy = centre + self.np_random.uniform(-1.0, 1.0, size=2) * half_range
            if all(np.linalg.norm(xy - np.asarray(p)[:2]) >= d for p, d in keep_away):
                return xy
        raise RuntimeError(f"{type(self).__name__}: no start position satisfies {keep_away}")

    # ---- success and reward ------------------------------------------------------------------
    def _success(self) -> bool:
        """The task's success test on the current simulator state."""
        raise NotImplementedError

    def _is_success(self, achieved_goal, desired_goal) -> bool:
        return bool(self._success())

    def outcome(self) -> str:
        """How the episode stands on the current simulator state, in a few words: ``"solved"`` or
        ``"not solved"`` here; tasks with more than one way to fail name them
        (:func:`reskill_rl.analysis.outcomes.episode_outcomes` counts them over episodes)."""
        return "solved" if self._success() else "not solved"

    def compute_reward(self, achieved_goal, desired_goal, info):
        """The goal part of the success test, vectorised over leading dims, for goal relabelling.

        It is 1 where ``achieved_goal`` lies within ``distance_threshold`` of ``desired_goal``. For
        tasks whose success also needs contacts or heights (Table Cleanup, Pyramid Stack), this is
        a necessary condition only; the reward the env returns is always the full test.
        """
        distance = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return (distance < self.distance_threshold).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = super().reset(seed=seed, options=options)
        self._last_obs = obs
        return obs, {**info, keys.UNSTABLE: False}

    def step(self, action):
        """One env step of ``action`` (``[4]``, finite; ``ValueError`` otherwise).

        A simulator blow-up (:data:`INSTABILITY_WARNINGS`, or a non-finite or huge state beyond
        :data:`MAX_STATE`) truncates the episode: ``info["sim_unstable"]`` is True, the
        observation is the last sane one, the reward 0 and ``is_success`` False, so no NaN or
        teleported state reaches a dataset or a training batch.

        This is gymnasium-robotics' ``BaseRobotEnv.step`` written out for these envs, with the
        same arithmetic in the same order, so the outputs are bitwise those of the parent's path
        (``tests/test_lean_step.py`` runs both side by side). What it leaves out is Python work
        the parent repeats on every step: name lookups in ``_set_action`` and ``_step_callback``
        (here ids resolved once in :meth:`_use_model`) and a ``compute_reward`` whose value the
        parent's caller (this method) never used.
        """
        action = np.asarray(action)
        if action.shape != (4,) or action.dtype.kind not in "fiu":  # float or (unsigned) integer
            raise ValueError(
                f"{type(self).__name__} takes an action of shape (4,) of numbers [dx, dy, dz, gripper], "
                f"got shape {action.shape} of {action.dtype}"
            )
        if not np.isfinite(action).all():
            raise ValueError(f"{type(self).__name__} got a non-finite action {action.tolist()}")
        warnings = self._instability_warnings()
        action = np.clip(action, self.action_space.low, self.action_space.high)
        self._set_action(action)
        self._mujoco_step(action)
        self._step_callback()
        if self.render_mode == "human":
            self.render()
        obs = self._get_obs()
        success = self._is_success(obs["achieved_goal"], self.goal)
        terminated = self.compute_terminated(obs["achieved_goal"], self.goal, None)
        truncated = self.compute_truncated(obs["achieved_goal"], self.goal, None)
        if self._instability_warnings() > warnings or not self._state_sane():
            info = {"is_success": False, keys.UNSTABLE: True}
            return {name: value.copy() for name, value in self._last_obs.items()}, 0.0, terminated, True, info
        self._last_obs = obs
        reward = float(success) if self._sparse_reward else self._shaped_reward(success)
        return obs, reward, terminated, truncated, {"is_success": success, keys.UNSTABLE: False}

    def _set_action(self, action: np.ndarray) -> None:
        """gymnasium-robotics' Fetch ``_set_action`` (mocap moves 0.05 m per unit, gripper to
        both fingers, zero when held) with the weld and actuator ids looked up once."""
        pos_delta = action[:3] * 0.05
        gripper = 0.0 if self.block_gripper else action[3]
        data = self.data
        for i, qpos_adr in enumerate(self._ctrl_qpos):
            data.ctrl[i] = gripper if qpos_adr is None else data.qpos[qpos_adr] + gripper
        for mocap, body in self._mocap_welds:
            data.mocap_pos[mocap] = data.xpos[body]
            data.mocap_quat[mocap] = data.xquat[body]
        data.mocap_pos[:] = data.mocap_pos + pos_delta
        data.mocap_quat[:] = data.mocap_quat + FIXED_GRIPPER_QUAT

    def _step_callback(self) -> None:
        if self.block_gripper:
            self._hold_fingers()

    def _hold_fingers(self) -> None:
        """Shut the fingers (qpos 0) and recompute the derived state, as gymnasium-robotics'
        Fetch ``_step_callback`` does for a blocked gripper."""
        self.data.qpos[self._finger_qpos] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def _state_sane(self) -> bool:
        """Whether ``qpos`` and ``qvel`` are finite and within :data:`MAX_STATE` (NaN fails the
        ``<=``, so one comparison per array covers both)."""
        return bool(np.abs(self.data.qpos).max() <= MAX_STATE and np.abs(self.data.qvel).max() <= MAX_STATE)

    def _instability_warnings(self) -> int:
        return int(self.data.warning.number[_WARNING_SLICE].sum())

    def _shaped_reward(self, success: bool) -> float:
        """This step's reward under a ``reward_style`` other than ``"sparse"``; the reference's
        unless a task has more styles."""
        return self._reference_reward()

    def _reference_reward(self) -> float:
        """The reference code's shaped reward of this step, for tasks with a ``reward_style``."""
        raise NotImplementedError
