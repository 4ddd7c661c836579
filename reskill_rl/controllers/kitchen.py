"""Scripted controllers for the seven Franka Kitchen sub-tasks, in the env's own joint-velocity actions.

Each controller reads the kitchen's flat state (:data:`~reskill_rl.envs.layout.KITCHEN_LAYOUT`,
``[59]``), poses a private copy of the kitchen's MuJoCo model at it (the arm's 9 joints and the 21
object joints) and steers the hand's ``end_effector`` site (between the fingertips) by operational-
space control (:class:`KitchenArm`): the position and orientation error to a waypoint, as a
per-step twist, through the site Jacobian (``mujoco.mj_jacSite``) by damped least squares; in the
Jacobian's null space a pull towards the start posture and a push away from joint limits, and a
joint that would still pass its limit is held there while the others make up the twist. Gravity's
sag is added (FrankaKitchen-v1 sets each position servo a step's travel from where the joint is, so
an arm commanded to stand still sinks), and the joint step becomes the action (one action unit is
0.16 rad per 0.08 s step); the two finger entries are +1 (open) or -1 (close).

The waypoints are attached to the part a sub-task moves (a handle, knob or switch, :class:`Part`),
so they move with it: approach (``approach`` m short of the grip, on its line; back through the
start posture first when the arm is elsewhere, as after another sub-task), grip (fingers closed on
the handle, or closed to push), then the drive: the waypoint is the grip point with the part's
joint advanced towards its goal, so the hand pulls the part along its own arc. Which phase runs is
read from the state alone (the part's joint, the hand's pose, the fingers' opening): the
controllers keep no memory between steps, like the Fetch ones. Once the joint is past its release
value the hand opens and backs away, leaving the part within ``BONUS_THRESH`` of its goal. The
kettle is moved by its handle: gripped from the front, lifted, carried to the top-left burner and
lowered there.

:class:`KitchenSequenceController` (``kitchen``) runs the seven one after another in an order drawn
per episode (:func:`draw_order`), never with the task's target sequence as a run of four: the
demonstrations of ``reskill collect --env reskill/FrankaKitchen-v0 --controllers kitchen``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import BONUS_THRESH, OBS_ELEMENT_GOALS, OBS_ELEMENT_INDICES

from reskill_rl.controllers.base import Controller
from reskill_rl.controllers.kitchen_arm import KitchenArm, hand_rotation, rotation_error, segment_distance
from reskill_rl.envs.kitchen import KITCHEN_TASKS
from reskill_rl.envs.layout import KITCHEN_LAYOUT

OPEN, CLOSE = 1.0, -1.0
"""Finger commands (each finger's action entry)."""


def state_index(qpos_index: int) -> int:
    """Where model ``qpos[qpos_index]`` sits in the kitchen state: the robot's 9 joint positions come
    first, then its 9 velocities, then the objects' 21 positions (model ``qpos[9:30]``)."""
    return qpos_index if qpos_index < 9 else qpos_index + 9


def sub_task_distance(state: np.ndarray, task: str) -> float:
    """Distance of sub-task ``task``'s joints in the kitchen state ``[59]`` from their goal: the norm
    FrankaKitchen-v1 compares with ``BONUS_THRESH`` (there on the simulator's joints; here on the
    observed ones, whose noise is about 1e-6)."""
    elements = [state_index(int(i)) for i in OBS_ELEMENT_INDICES[task]]
    return float(np.linalg.norm(state[elements] - OBS_ELEMENT_GOALS[task]))


def sub_task_done(state: np.ndarray, task: str) -> bool:
    """Whether sub-task ``task`` counts as completed in the kitchen state ``[59]`` (within ``BONUS_THRESH``)."""
    return sub_task_distance(state, task) < BONUS_THRESH


class KitchenController(Controller):
    """Base of the kitchen controllers: the sub-task ``task`` (a key of FrankaKitchen-v1's
    ``OBS_ELEMENT_GOALS``), its joints in the state, and the arm model that turns hand waypoints
    into actions ``[9]`` (unclipped joint velocities in action units, then the two fingers)."""

    layout = KITCHEN_LAYOUT
    task: ClassVar[str]
    approach: ClassVar[float] = 0.1
    """Distance (m) short of the grip, along the hand's pointing axis, from which the hand moves in."""
    reach_tolerance: ClassVar[float] = 0.02
    """Distance (m) from the grip within which the hand counts as there."""
    turn_tolerance: ClassVar[float] = 0.15
    """Orientation error (rad) within which the hand counts as aligned."""
    detour: ClassVar[float] = 0.1
    """How far (m) the hand may be from the straight path between its start-posture position and the
    approach's start before it goes back to the start posture first (as after another sub-task): the
    approaches are made along that path, where the arm has room and a good posture."""

    def __init__(self) -> None:
        self.arm = KitchenArm()
        self.elements = [state_index(int(i)) for i in OBS_ELEMENT_INDICES[self.task]]

    def done(self, state: np.ndarray) -> bool:
        """:func:`sub_task_done` of this controller's sub-task."""
        return sub_task_done(state, self.task)

    def grip(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the hand's site goes ``[3]`` (m) to hold the part in ``state`` (posed), and how it
        is turned ``[3, 3]``."""
        raise NotImplementedError

    def finished(self, state: np.ndarray) -> bool:
        """Whether the sub-task is done and the hand has backed away from its part (most of the way
        to where :meth:`retreat` takes it), so another controller may take the arm."""
        if not self.done(state):
            return False
        self.arm.pose(state)
        grip_pos, grip_rot = self.grip(state)
        away = np.linalg.norm(self.retreat_offset(grip_rot))
        return bool(np.linalg.norm(grip_pos - self.arm.hand_pose()[0]) > 0.8 * away)

    def aside(self) -> np.ndarray:
        """Where (m, world frame) ``[3]`` the hand backs away to once it lets go, from ``approach``
        short of the grip: out of the way of the part it has moved."""
        return np.zeros(3)

    def retreat_offset(self, grip_rot: np.ndarray) -> np.ndarray:
        """Where (m) ``[3]`` the hand backs away to once it lets go, from the grip."""
        return -self.approach * grip_rot[:, 2] + self.aside()

    def fingers_opening(self, state: np.ndarray) -> float:
        """Sum of the two finger joints (m): 0.08 open, about a handle's width when closed on it."""
        return float(state[7] + state[8])

    def towards(self, grip_pos: np.ndarray, grip_rot: np.ndarray, fingers: float) -> np.ndarray:
        """Action that brings the hand to the grip along its approach line (with ``fingers``: open
        for a grasp, closed for a push). The waypoint is on that line: ``approach`` short of the grip
        while the hand is far off the line, else at the hand's own depth, moved in by up to a step
        the closer the hand is to the line and to the grip's orientation, so the hand slides onto
        the line and then in along it, never sideways into the part."""
        hand_pos, hand_rot = self.arm.hand_pose()
        pointing = grip_rot[:, 2]
        offset = grip_pos - hand_pos
        along = offset @ pointing
        lateral = np.linalg.norm(offset - along * pointing)
        if lateral > 2.5 * self.reach_tolerance:
            start = grip_pos - self.approach * pointing
            if segment_distance(hand_pos, self.arm.home, start) > self.detour:
                return self.arm.home_action(fingers)
            return self.arm.action(start, grip_rot, fingers)
        turn = np.linalg.norm(rotation_error(grip_rot, hand_rot))
        on_line = max(0.0, 1.0 - lateral / self.reach_tolerance) * max(0.0, 1.0 - turn / (2 * self.turn_tolerance))
        depth = np.clip(along - on_line * self.arm.max_step, 0.0, self.approach)
        return self.arm.action(grip_pos - depth * pointing, grip_rot, fingers)

    def at(self, pos: np.ndarray, rot: np.ndarray, tolerance: float) -> bool:
        """Whether the hand is within ``tolerance`` (m) of ``pos`` and aligned with ``rot``."""
        hand_pos, hand_rot = self.arm.hand_pose()
        close = np.linalg.norm(pos - hand_pos) < tolerance
        return bool(close and np.linalg.norm(rotation_error(rot, hand_rot)) < self.turn_tolerance)

    def retreat(self, state: np.ndarray, grip_pos: np.ndarray, grip_rot: np.ndarray) -> np.ndarray:
        """Let go and back away: open the fingers in place, then move to :meth:`retreat_offset`
        from the grip."""
        if self.fingers_opening(state) < 0.07 and self.at(grip_pos, grip_rot, 0.03):
            hand_pos, hand_rot = self.arm.hand_pose()
            return self.arm.action(hand_pos, hand_rot, OPEN)
        return self.arm.action(grip_pos + self.retreat_offset(grip_rot), grip_rot, OPEN)


@dataclass(frozen=True)
class Part:
    """A hinged or sliding part, where the hand holds it and how far it is moved.

    Attributes:
        body: the body that moves with the part's joint; the grip and hand axes are in its frame.
        joint: the joint the sub-task turns or slides.
        grip: where the hand's site goes (m, body frame).
        pointing: the hand's pointing axis (body frame at the joint's start value).
        fingers: the fingers' travel axis (body frame at the joint's start value).
        drive: joint value (rad or m) the drive aims at, past the release value.
        release: joint value at which the hand lets go (inside the goal's threshold).
        speed: how far (rad or m) the drive advances the joint's waypoint per step.
        width: the handle's width (m) the fingers close on; ``None`` pushes with closed fingers.
        turn: the hand turns with the body (a knob); otherwise it keeps the start orientation and
            a round handle turns in the fingers (a door), which keeps the arm within reach.
        aside: where (m, world frame) the hand backs away to once it lets go, from ``approach``
            short of the grip: out of the way of the part it has moved.
    """

    body: str
    joint: str
    grip: tuple[float, float, float]
    pointing: tuple[float, float, float]
    fingers: tuple[float, float, float]
    drive: float
    release: float
    speed: float
    width: float | None = None
    turn: bool = False
    aside: tuple[float, float, float] = (0.0, 0.0, 0.0)


class PartController(KitchenController):
    """Open, turn or slide a :class:`Part`: approach its grip, close the fingers on it (or close them
    to push), move the grip along the part's joint towards its goal, let go at the release value and
    back away.

    1. joint past ``release``, or the sub-task done and the fingers not on the handle: open the
       fingers and back away (so a part that settles back a little is not gripped again);
    2. hand at the grip and the fingers closed on the handle (or pushing): aim at the grip with the
       joint ``speed`` further towards ``drive``;
    3. hand at the grip: close the fingers (open them again if they closed on nothing);
    4. otherwise approach the grip, fingers open (closed for a push).
    """

    part: ClassVar[Part]

    def act(self, state: np.ndarray) -> np.ndarray:
        self.arm.pose(state)
        part = self.part
        value = self.value(state)
        sign = np.sign(part.drive - part.release)
        grip_pos, grip_rot = self.grip_pose(value)
        pushing = part.width is None
        contact = pushing or self.holding(state)
        if sign * (value - part.release) > 0 or (self.done(state) and not contact):
            return self.retreat(state, grip_pos, grip_rot)
        if self.at(grip_pos, grip_rot, 1.5 * self.reach_tolerance if contact else self.reach_tolerance):
            if contact:
                ahead = value + sign * min(part.speed, abs(part.drive - value))
                return self.arm.action(*self.grip_pose(ahead), CLOSE)
            if self.fingers_opening(state) < part.width - 0.015:  # closed on nothing: open, try again
                return self.arm.action(grip_pos - self.approach * grip_rot[:, 2], grip_rot, OPEN)
            return self.arm.action(grip_pos, grip_rot, CLOSE)
        return self.towards(grip_pos, grip_rot, CLOSE if pushing else OPEN)

    def value(self, state: np.ndarray) -> float:
        """The part's joint (rad or m) in ``state``."""
        return float(state[state_index(self.arm.qpos_index(self.part.joint))])

    def grip(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.grip_pose(self.value(state))

    def aside(self) -> np.ndarray:
        return np.array(self.part.aside)

    def holding(self, state: np.ndarray) -> bool:
        """Whether the fingers are closed on the handle (their opening about its width)."""
        width = self.part.width
        return width is not None and width - 0.015 < self.fingers_opening(state) < width + 0.012

    def grip_pose(self, value: float) -> tuple[np.ndarray, np.ndarray]:
        """Where the hand's site goes ``[3]`` (m) and how it is turned ``[3, 3]`` with the part's
        joint at ``value``."""
        part = self.part
        pos, rot = self.arm.frame(part.body, part.joint, value)
        start_rot = rot if part.turn else self.arm.frame(part.body, part.joint, 0.0)[1]
        hand = start_rot @ hand_rotation(np.array(part.pointing), np.array(part.fingers))
        return pos + rot @ np.array(part.grip), hand


class MicrowaveController(PartController):
    """Open the microwave door by its vertical handle (goal -0.75 rad; let go past -0.6)."""

    name = "microwave"
    task = "microwave"
    part = Part(
        body="microdoorroot",
        joint="microwave",
        grip=(0.475, -0.128, 0.0),
        pointing=(0.0, 1.0, 0.0),
        fingers=(1.0, 0.0, 0.0),
        drive=-0.8,
        release=-0.6,
        speed=0.08,
        width=0.042,
    )


class SlideCabinetController(PartController):
    """Slide the cabinet door open to the right by its vertical handle (goal 0.37 m; let go past 0.3)."""

    name = "slide_cabinet"
    task = "slide cabinet"
    part = Part(
        body="slidelink",
        joint="slide_cabinet",
        grip=(-0.183, -0.143, 0.0),
        pointing=(0.0, 1.0, 0.0),
        fingers=(1.0, 0.0, 0.0),
        drive=0.4,
        release=0.3,
        speed=0.03,
        width=0.046,
    )


class HingeCabinetController(PartController):
    """Swing the hinge cabinet's right door open by its vertical handle (FrankaKitchen-v1's goal:
    that door at 1.45 rad, the left one shut; let go past 1.4), then back away below the door, which
    now stands open towards the robot."""

    name = "hinge_cabinet"
    task = "hinge cabinet"
    part = Part(
        body="hingerightdoor",
        joint="right_hinge_cabinet",
        grip=(-0.302, -0.148, 0.0),
        pointing=(0.0, 1.0, 0.0),
        fingers=(1.0, 0.0, 0.0),
        drive=1.57,
        release=1.4,
        speed=0.08,
        width=0.046,
        aside=(0.0, 0.0, -0.3),
    )


class LightSwitchController(PartController):
    """Push the light switch's lever to the left with the closed fingers (goal -0.69 rad; let go
    past -0.6)."""

    name = "light_switch"
    task = "light switch"
    part = Part(
        body="lightswitchroot",
        joint="light_switch",
        grip=(0.07, -0.095, 0.0),
        pointing=(0.0, 1.0, 0.0),
        fingers=(1.0, 0.0, 0.0),
        drive=-0.7,
        release=-0.6,
        speed=0.3,
    )


def knob(body: str, joint: str) -> Part:
    """An oven knob, turned by its bar: the hand grips the bar from the front and a little above
    (pointing 0.3 rad down, which keeps the wrist off its limit at the lower knobs), then turns with
    the knob (goal about -0.9 rad; it lets go past -0.75, which the wrist reaches before its limit)."""
    return Part(
        body=body,
        joint=joint,
        grip=(0.0, 0.3 * 0.032, 0.038 + 0.95 * 0.032),
        pointing=(0.0, -0.3, -0.95),
        fingers=(1.0, 0.0, 0.0),
        drive=-1.0,
        release=-0.75,
        speed=0.12,
        width=0.03,
        turn=True,
    )


class BottomBurnerController(PartController):
    """Turn on the bottom burner (the lower left knob)."""

    name = "bottom_burner"
    task = "bottom burner"
    part = knob("knob 2", "knob_Joint_2")


class TopBurnerController(PartController):
    """Turn on the top burner (the upper left knob)."""

    name = "top_burner"
    task = "top burner"
    part = knob("knob 4", "knob_Joint_4")


class KettleController(KitchenController):
    """Move the kettle from the bottom-left to the top-left burner by its handle.

    1. kettle at the goal (xy within ``place_tolerance``) and down on the burner: let go, back away;
    2. handle gripped: lift the kettle ``lift`` above its burner, carry it over the goal, lower it;
    3. hand at the handle: close the fingers;
    4. otherwise approach the handle from the front, hand level, fingers open above and below it.
    """

    name = "kettle"
    task = "kettle"
    lift = 0.08
    """Height (m) the kettle is carried above the burners: clear of the stove top even when it swings
    on its handle (the fingers hold a round bar, so it can)."""
    place_tolerance = 0.03
    handle_width = 0.064
    """The handle's diameter (m)."""
    carry_step = 0.015
    """How far (m) the carried kettle's waypoint runs ahead of it per step."""
    grip_offset = np.array([0.0, -0.02, 0.0])
    """Hand site relative to the handle's centre (m, world frame): just short of it, so the handle
    sits deep between the fingertips."""
    GRIP_ROT = hand_rotation(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    """The hand level, pointing along +y (away from the robot), fingers opening vertically."""

    def __init__(self) -> None:
        super().__init__()
        kettle = self.arm.qpos_index("kettle")
        self.handle = self.arm.model.site("kettle_site").id
        self.start = self.arm.model.key_qpos[0][kettle : kettle + 2].copy()
        """The kettle's start position (m, xy), on the bottom-left burner: it is carried along the
        line from there to the goal, clear of the microwave on its left."""

    def grip(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.arm.data.site_xpos[self.handle] + self.grip_offset, self.GRIP_ROT

    def act(self, state: np.ndarray) -> np.ndarray:
        self.arm.pose(state)
        kettle = state[self.elements[:3]]
        goal = OBS_ELEMENT_GOALS[self.task][:3]
        grip = self.grip(state)[0]
        if np.linalg.norm(goal[:2] - kettle[:2]) < self.place_tolerance and kettle[2] < goal[2] + 0.01:
            return self.retreat(state, grip, self.GRIP_ROT)
        holding = abs(self.fingers_opening(state) - self.handle_width) < 0.012
        if holding and self.at(grip, self.GRIP_ROT, 0.03):
            hand = self.arm.hand_pose()[0]
            return self.arm.action(hand + self.waypoint(kettle, goal) - kettle, self.GRIP_ROT, CLOSE)
        if self.at(grip, self.GRIP_ROT, self.reach_tolerance):
            return self.arm.action(grip, self.GRIP_ROT, CLOSE)
        return self.towards(grip, self.GRIP_ROT, OPEN)

    def waypoint(self, kettle: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Where (m) ``[3]`` the carried kettle goes next: up to the carrying height where it is, then
        along the line from its start to the goal, ``carry_step`` beyond its progress on that line
        (so a drift off the line is taken back at once), then down onto the goal."""
        carry_z = goal[2] + self.lift
        if np.linalg.norm(goal[:2] - kettle[:2]) < self.place_tolerance / 2:
            return goal
        if kettle[2] < carry_z - 0.02:
            return np.array([kettle[0], kettle[1], carry_z])
        path = goal[:2] - self.start
        length = np.linalg.norm(path)
        progress = (kettle[:2] - self.start) @ path / length
        ahead = self.start + min(progress + self.carry_step, length) * path / length
        return np.array([*ahead, carry_z])


KITCHEN_CONTROLLERS: dict[str, type[KitchenController]] = {
    controller.name: controller
    for controller in (
        MicrowaveController,
        KettleController,
        BottomBurnerController,
        TopBurnerController,
        LightSwitchController,
        SlideCabinetController,
        HingeCabinetController,
    )
}
"""Controller name -> class, one per FrankaKitchen-v1 sub-task (``name`` is the sub-task's with ``_``)."""


class KitchenSequenceController(Controller):
    """The sub-task controllers one after another, in ``order``: each step runs the first sub-task of
    the order not yet :meth:`~KitchenController.finished` (so a sub-task undone by a later one is
    taken up again), and holds the arm still, fingers open, once all are. ``order`` starts as the
    listing of :data:`KITCHEN_CONTROLLERS`; :meth:`for_episode` draws a new one per episode."""

    name = "kitchen"
    layout = KITCHEN_LAYOUT

    def __init__(self) -> None:
        self.controllers = {cls.task: cls() for cls in KITCHEN_CONTROLLERS.values()}
        self.order: tuple[str, ...] = tuple(self.controllers)

    def for_episode(self, rng: np.random.Generator) -> KitchenSequenceController:
        """This controller with an order drawn from ``rng`` (:func:`draw_order`) for the next episode."""
        self.order = draw_order(rng)
        return self

    def current(self, state: np.ndarray) -> str | None:
        """The sub-task the controller works on in ``state`` (``None`` once all are finished)."""
        return next((task for task in self.order if not self.controllers[task].finished(state)), None)

    def act(self, state: np.ndarray) -> np.ndarray:
        task = self.current(state)
        if task is not None:
            return self.controllers[task].act(state)
        arm = self.controllers[self.order[0]].arm
        arm.pose(state)
        return arm.action(*arm.hand_pose(), OPEN)


def contains_run(order: tuple[str, ...], run: tuple[str, ...] = KITCHEN_TASKS) -> bool:
    """Whether ``run`` (default the task's target sequence) appears in ``order`` as consecutive entries."""
    return any(tuple(order[i : i + len(run)]) == tuple(run) for i in range(len(order) - len(run) + 1))


BLOCKS: dict[str, tuple[str, ...]] = {"hinge cabinet": ("top burner", "slide cabinet")}
"""Sub-task -> the sub-tasks its result blocks: the hinge cabinet's right door, once open, stands
over the top knob and in front of the slide cabinet's handle, where the arm would strike it."""


def blocked(task: str, earlier: tuple[str, ...]) -> bool:
    """Whether one of the sub-tasks ``earlier`` :data:`BLOCKS` ``task``."""
    return any(task in BLOCKS.get(before, ()) for before in earlier)


def feasible(order: tuple[str, ...]) -> bool:
    """Whether no sub-task of ``order`` comes after one that :data:`BLOCKS` it."""
    return not any(blocked(task, order[:i]) for i, task in enumerate(order))


def draw_order(rng: np.random.Generator) -> tuple[str, ...]:
    """A random order of the seven sub-tasks, less those that come after a sub-task that
    :data:`BLOCKS` them (so every sub-task is equally likely early in the order), in which the
    target sequence (microwave, kettle, bottom burner, light switch) is not a run of four:
    demonstrations never show it whole."""
    tasks = [cls.task for cls in KITCHEN_CONTROLLERS.values()]
    while True:
        drawn = [tasks[i] for i in rng.permutation(len(tasks))]
        order = tuple(task for i, task in enumerate(drawn) if not blocked(task, tuple(drawn[:i])))
        if not contains_run(order):
            return order
