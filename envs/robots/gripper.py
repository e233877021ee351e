"""The grippers -- MuJoCo Menagerie's Robotiq 2F-85 (or the built-in parallel jaw of
:mod:`envs.robots.builtin_gripper` when no Menagerie copy is found) and the Franka Hand of Menagerie's
Panda (``hand.xml``) -- on a free-floating 6-DoF base or on a robot's flange, and the ids the
controllers read from a compiled model.

Which model: :class:`HandModel` (``--gripper 2f85|franka_hand``: :data:`HAND_MODELS`) names the
gripper; :func:`resolve_gripper` finds where it comes from (``"auto"``: an explicit Menagerie path,
``$MENAGERIE_ROOT``, the ``mujoco_menagerie`` package, then -- for the 2F-85 only -- the built-in
gripper with one warning saying so; ``"menagerie"``: Menagerie or an error; ``"builtin"``: the
2F-85's stand-in). Every model carries the names :class:`GripperHandles` reads (prefixed
``gripper/``), so everything downstream is the same code.

A gripper parented to a mocap body cannot lift (mocap bodies have no velocity, the pads
slide), so the gripper hangs from its own free body ``gripper_base``, welded to the mocap
body ``gripper_mocap`` with a soft weld (solref 0.01 1). Moving the mocap drags the gripper;
its contacts then see real velocities. Gripper bodies get ``gravcomp=1`` so the weld only
carries accelerations (without it the 1 kg gripper sags ~2 mm under the soft weld).

Frames (all metres, MuJoCo quaternions (w, x, y, z)):
- ``base``: the free body (or the flange), the gripper's root body's parent frame.
- ``grasp``: origin at the ``pinch`` site (between the pads), z = approach axis (from the
  palm towards the fingertips), x = closing axis (the fingers move along +-x), y = z cross x.
  The 2F-85's pinch site is 0.1558 m along the mount's +z and its fingers close along the mount's
  x axis, so ``R_base_grasp = I``. The Franka Hand gets a pinch site at Franka's tool centre
  point, 0.1034 m along the hand's z axis, its x along the hand's y axis (the fingers slide along
  it); ``T_base_grasp`` is that site's pose in the base frame, read from the compiled model.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from envs.errors import EnvConfigError, MenagerieNotFoundError
from envs.robots.geometry import DEFAULT_FORCE_LIMIT, FRANKA_GRIP_FORCE, FRANKA_HAND, ROBOTIQ_2F85, HandGeometry
from envs.robots.menagerie import FRANKA_PANDA, MENAGERIE_ENV_VAR, ROBOTIQ_2F85 as ROBOTIQ_2F85_FOLDER, resolve_robot_folder
from sim.camera import mat_to_quat_wxyz
from sim.pose import Pose

PREFIX = "gripper/"
MOCAP_BODY = "gripper_mocap"
BASE_BODY = "gripper_base"
WELD_NAME = "gripper_weld"
PINCH_SITE = PREFIX + "pinch"
# Weld softness: time constant 0.01 s, critically damped (the prototype's value).
WELD_SOLREF = (0.01, 1.0)
GRIPPER_CHOICES = ("auto", "menagerie", "builtin")  # WorldConfig.gripper, --gripper-source: where its model comes from
ROBOT_CHOICES = ("2f85", "panda")  # WorldConfig.robot (and records' robot): the floating gripper, or the Panda carrying it
# t6d bench --robot: the word a user says -> WorldConfig.robot ("2f85" stays the records' word for the floating hand)
ROBOT_WORDS = {"floating": "2f85", "panda": "panda"}

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class HandModel:
    """One gripper model: its Menagerie file and root body, the names (unprefixed) of its actuator,
    driver joint and pad bodies, its controls, its default force limit [N] and its planning geometry.

    ctrl_open, ctrl_closed: the actuator's control when open / closed (the 2F-85: 0 .. 255; the Franka
        Hand the reverse, 255 open .. 0 closed). driver_joint: the joint whose range maps the opening
        linearly (``driver_open_high``: its range's upper end is open). pinch: the model's own pinch
        site, or None for one added at ``pinch_offset`` [m] on the root body, x along its y axis.
    """

    name: str
    label: str
    geometry: HandGeometry
    menagerie_folder: str
    xml: str
    root_body: str
    actuator: str
    driver_joint: str
    pad_bodies: tuple[str, str]
    ctrl_open: float
    ctrl_closed: float
    max_opening: float  # [m] the pads' distance when open
    default_force_limit: float  # [N] the actuator's limit a world sets (WorldConfig.force_limit None)
    driver_open_high: bool = False
    pinch: str | None = "pinch"
    pinch_offset: float = 0.0
    has_builtin: bool = False  # a built-in stand-in exists (envs.robots.builtin_gripper)
    adjust: Callable[[Any], None] | None = None  # the documented changes to the Menagerie model, on the scene's spec


ROBOTIQ_2F85_MODEL = HandModel(
    name="2f85", label="robotiq_2f85 (Menagerie)", geometry=ROBOTIQ_2F85, menagerie_folder=ROBOTIQ_2F85_FOLDER,
    xml="2f85.xml", root_body="base_mount", actuator="fingers_actuator", driver_joint="right_driver_joint",
    pad_bodies=("left_pad", "right_pad"), ctrl_open=0.0, ctrl_closed=255.0, max_opening=0.085,
    default_force_limit=DEFAULT_FORCE_LIMIT, has_builtin=True)


def _franka_hand_changes(spec) -> None:
    """The Franka Hand as :func:`mount_gripper` documents it, on the scene's spec once attached: its servo
    pushing the force limit at any width, stiff finger stops, no finger-finger contact."""
    act = spec.actuator(PREFIX + "actuator8")
    closed, opened, kp, kv = -0.014, 0.040, 10_000.0, 100.0
    act.gainprm[0] = kp * (opened - closed) / 255.0
    act.biasprm[:3] = [kp * closed, -kp, -kv]
    # Closed on nothing the fingers meet at their stops with the full force: the default soft
    # limits (20 ms) let 70 N push each 10 mm past, the fingers' convex hulls into each other,
    # and their contact then locked them shut. Stiff limits, and no finger-finger contact (the
    # stops keep them apart, as the real hand's mechanism does).
    for j in ("finger_joint1", "finger_joint2"):
        spec.joint(PREFIX + j).solref_limit = [0.004, 1.0]
    spec.add_exclude(bodyname1=PREFIX + "left_finger", bodyname2=PREFIX + "right_finger")


# The Franka Hand: its one actuator drives the mean of the two finger slides (a tendon), so each
# finger squeezes half the actuator's force: the limit is twice the real hand's 70 N per finger.
FRANKA_HAND_MODEL = HandModel(
    name="franka_hand", label="franka_hand (Menagerie)", geometry=FRANKA_HAND, menagerie_folder=FRANKA_PANDA,
    xml="hand.xml", root_body="hand", actuator="actuator8", driver_joint="finger_joint1",
    pad_bodies=("left_finger", "right_finger"), ctrl_open=255.0, ctrl_closed=0.0, max_opening=0.080,
    default_force_limit=2 * FRANKA_GRIP_FORCE, driver_open_high=True, pinch=None, pinch_offset=0.1034,
    adjust=_franka_hand_changes)
HAND_MODELS: dict[str, HandModel] = {m.name: m for m in (ROBOTIQ_2F85_MODEL, FRANKA_HAND_MODEL)}
GRIPPER_MODELS = tuple(HAND_MODELS)  # t6d bench --gripper: the gripper's model, whatever the robot carrying it
MENAGERIE_LABEL = ROBOTIQ_2F85_MODEL.label  # what records without a gripper field were made with
# The 2F-85's names, as the built-in gripper and older callers know them
ACTUATOR = PREFIX + ROBOTIQ_2F85_MODEL.actuator
CTRL_OPEN, CTRL_CLOSED = ROBOTIQ_2F85_MODEL.ctrl_open, ROBOTIQ_2F85_MODEL.ctrl_closed
MAX_OPENING = ROBOTIQ_2F85_MODEL.max_opening


def hand_model(name: str) -> HandModel:
    """The :class:`HandModel` called ``name`` (one of :data:`GRIPPER_MODELS`), or an ``EnvConfigError``."""
    if name not in HAND_MODELS:
        raise EnvConfigError(f"the gripper model is one of {', '.join(GRIPPER_MODELS)}, found {name!r}")
    return HAND_MODELS[name]


@dataclass(frozen=True)
class GripperModel:
    """The gripper a scene gets: ``kind`` ``"menagerie"`` (its ``folder``) or ``"builtin"`` (the
    2F-85's stand-in), of model ``hand`` (:data:`GRIPPER_MODELS`)."""

    kind: str
    folder: Path | None = None
    hand: str = "2f85"

    @property
    def model(self) -> HandModel:
        return HAND_MODELS[self.hand]

    @property
    def geometry(self) -> HandGeometry:
        """The planning geometry (the built-in gripper is made to the 2F-85's)."""
        return self.model.geometry

    @property
    def label(self) -> str:
        """The name records and reports carry: ``robotiq_2f85 (Menagerie)``, ``franka_hand (Menagerie)``
        or ``builtin_parallel_jaw``."""
        from envs.robots.builtin_gripper import LABEL

        return self.model.label if self.kind == "menagerie" else LABEL


def resolve_gripper(choice: str = "auto", menagerie_path: str | os.PathLike | None = None,
                    hand: str = "2f85") -> GripperModel:
    """The gripper of model ``hand`` for ``choice`` (one of :data:`GRIPPER_CHOICES`).

    ``"auto"``: Menagerie's model when :func:`envs.robots.menagerie.resolve_robot_folder` finds it
    (explicit path, ``$MENAGERIE_ROOT``, the ``mujoco_menagerie`` package), else -- the 2F-85 only --
    the built-in gripper, with one warning saying so. ``"menagerie"``, and a model without a
    built-in stand-in: raises :class:`envs.errors.MenagerieNotFoundError` when not found.
    ``"builtin"``: never looks (the 2F-85's stand-in; another model is an ``EnvConfigError``).
    """
    if choice not in GRIPPER_CHOICES:
        raise EnvConfigError(f"gripper must be one of {GRIPPER_CHOICES}, found {choice!r}")
    spec = hand_model(hand)
    if choice == "builtin":
        if not spec.has_builtin:
            raise EnvConfigError(f"there is no built-in {spec.geometry.title} ({spec.name}): it comes from Menagerie "
                                 f"(--gripper-source auto or menagerie, {MENAGERIE_ENV_VAR}=/path/to/mujoco_menagerie)")
        return GripperModel("builtin", hand=hand)
    try:
        return GripperModel("menagerie", resolve_robot_folder(spec.menagerie_folder, menagerie_path), hand)
    except MenagerieNotFoundError:
        if choice == "menagerie" or not spec.has_builtin:
            raise
    log.warning("no MuJoCo Menagerie Robotiq 2F-85 found: using the built-in parallel-jaw gripper "
                "(set %s=/path/to/mujoco_menagerie for Menagerie's)", MENAGERIE_ENV_VAR)
    return GripperModel("builtin", hand=hand)


def add_floating_gripper(spec, T_world_base: Pose, gripper: GripperModel, force_limit: float | None = None) -> None:
    """Attach ``gripper`` to ``spec`` on a free body welded to a mocap body, both at ``T_world_base``
    (see :func:`mount_gripper` for the options and ``force_limit`` [N])."""
    import mujoco

    quat = mat_to_quat_wxyz(T_world_base.R)
    spec.worldbody.add_body(name=MOCAP_BODY, mocap=True, pos=T_world_base.t, quat=quat)
    base = spec.worldbody.add_body(name=BASE_BODY, pos=T_world_base.t, quat=quat, gravcomp=1.0)
    base.add_freejoint(name="gripper_free")
    # A small inertia of its own keeps the free body well conditioned before the mount's mass.
    base.add_geom(name="gripper_base_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01, 0, 0],
                  contype=0, conaffinity=0, group=4, mass=0.05)
    mount_gripper(spec, base, gripper, force_limit)
    weld = spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, name=WELD_NAME, name1=MOCAP_BODY, name2=BASE_BODY,
                             objtype=mujoco.mjtObj.mjOBJ_BODY, solref=list(WELD_SOLREF))
    # Explicit data: MjSpec's default is not the XML default (relpose from qpos0) -- it left a
    # 1 m offset. Layout: anchor (3), relpose pos (3), relpose quat wxyz (4), torquescale, 1.
    weld.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 1], dtype=np.float64)


def mount_gripper(spec, parent_body, gripper: GripperModel, force_limit: float | None = None) -> None:
    """Attach ``gripper`` (names prefixed ``gripper/``) to ``parent_body`` at its origin, its bodies
    ``gravcomp=1``, elliptic friction cones (``attach`` does not carry the child's ``<option>`` over;
    impratio 10, Menagerie's "for better noslip", is ``sim.scene.SceneConfig.impratio``'s default),
    and the actuator's ``forcerange`` +-``force_limit`` [N] (None: the model's
    ``HandModel.default_force_limit``).

    Menagerie's 2F-85 (``base_mount``): the tendon actuator's +-5 N overridden. The Franka Hand
    (``hand.xml``'s ``hand``, as Menagerie's ``panda.xml`` carries it): a pinch site added at the tool
    centre point, and its finger servo made to squeeze the real hand's force -- Menagerie's maps ctrl
    0..255 to a mean finger slide of 0..40 mm with 100 N/m, ~1.5 N per finger on a 60 mm object; here
    ctrl 0..255 maps to -14..40 mm with 10,000 N/m and 100 N s/m (about critically damped on the
    fingers' 0.23 kg with their armature), so a closed hand pushes its force limit at any width (the
    closed target lies 14 mm = 140 N / 10,000 N/m past the stops), open it holds 40 mm per finger;
    the executor's 0.5 s ramp then moves each finger at ~0.11 m/s. The built-in gripper: :func:`envs.robots.builtin_gripper.mount_builtin_gripper`.
    """
    import mujoco

    hand = gripper.model
    force_limit = hand.default_force_limit if force_limit is None else force_limit
    if gripper.kind == "builtin":
        from envs.robots.builtin_gripper import mount_builtin_gripper

        mount_builtin_gripper(spec, parent_body, force_limit)
        return
    child = mujoco.MjSpec.from_file(str(Path(gripper.folder) / hand.xml))
    if hand.pinch is None:
        s45 = float(np.sqrt(0.5))
        child.body(hand.root_body).add_site(name="pinch", pos=[0.0, 0.0, hand.pinch_offset], quat=[s45, 0.0, 0.0, s45],
                                            size=[0.005, 0, 0], group=5)
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    child.option.integrator = spec.option.integrator  # the scene's (hand.xml says implicitfast: no conflict)
    parent_body.add_frame().attach_body(child.body(hand.root_body), PREFIX, "")
    for b in spec.bodies:
        if b.name.startswith(PREFIX):
            b.gravcomp = 1.0
    act = spec.actuator(PREFIX + hand.actuator)
    if hand.adjust is not None:
        hand.adjust(spec)
    act.forcerange = [-force_limit, force_limit]


@dataclass
class GripperHandles:
    """Ids into a compiled model with a floating gripper (see :func:`add_floating_gripper`) or
    one on a flange, and the gripper model's controls. ``opening`` maps the driver joint linearly
    from its open to its closed value (``driver_range``): 0..0.8 rad on Menagerie's 2F-85,
    0..``TRAVEL`` m on the built-in one, 40..0 mm on the Franka Hand's finger."""

    mocap_id: int
    base_body: int
    base_qpos: int  # qpos address of the free joint (7 values: pos, quat wxyz)
    base_dof: int  # qvel address (6 values)
    actuator: int
    pinch_site: int
    gripper_bodies: np.ndarray  # bool (nbody,): True for the gripper's bodies
    pad_bodies: tuple[int, int]
    driver_qpos: int  # right driver joint [rad or m]
    T_base_grasp: Pose
    driver_range: tuple[float, float] = (0.0, 0.8)  # driver qpos when open, when closed
    ctrl_open: float = CTRL_OPEN  # the actuator's control when open, when closed
    ctrl_closed: float = CTRL_CLOSED
    max_opening: float = MAX_OPENING  # [m]

    @classmethod
    def from_model(cls, model, data, base_body: str = BASE_BODY, hand: HandModel = ROBOTIQ_2F85_MODEL) -> GripperHandles:
        """Ids of gripper model ``hand`` mounted on ``base_body`` (the floating base, or a robot's
        flange body); mocap and free-joint fields are -1 when the base has neither."""
        import mujoco

        def bid(name):
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)

        base = bid(base_body)
        jnt = model.body_jntadr[base]
        free = jnt >= 0 and model.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_FREE
        mocap = bid(MOCAP_BODY)
        gripper = np.zeros(model.nbody, dtype=bool)
        for b in range(model.nbody):
            r = b
            while r > 0 and r != base:
                r = model.body_parentid[r]
            gripper[b] = r == base
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, PINCH_SITE)
        mujoco.mj_kinematics(model, data)
        T_world_base = Pose(data.xmat[base].reshape(3, 3), data.xpos[base])
        T_world_pinch = Pose(data.site_xmat[site].reshape(3, 3), data.site_xpos[site])
        # The 2F-85's pinch site's own axes are the Menagerie ``base`` body's (rotated -90 deg about
        # z): the grasp frame keeps only its position and takes the mount's axes (x = closing). A
        # pinch site added here (the Franka Hand's) carries the grasp frame's axes.
        T_base_pinch = T_world_base.inverse() @ T_world_pinch
        T_base_grasp = Pose(np.eye(3), T_base_pinch.t) if hand.pinch is not None else T_base_pinch
        driver = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, PREFIX + hand.driver_joint)
        lo, hi = float(model.jnt_range[driver, 0]), float(model.jnt_range[driver, 1])
        return cls(
            mocap_id=int(model.body_mocapid[mocap]) if mocap >= 0 else -1, base_body=base,
            base_qpos=int(model.jnt_qposadr[jnt]) if free else -1, base_dof=int(model.jnt_dofadr[jnt]) if free else -1,
            actuator=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, PREFIX + hand.actuator),
            pinch_site=site, gripper_bodies=gripper,
            pad_bodies=(bid(PREFIX + hand.pad_bodies[0]), bid(PREFIX + hand.pad_bodies[1])),
            driver_qpos=int(model.jnt_qposadr[driver]), T_base_grasp=T_base_grasp,
            driver_range=(hi, lo) if hand.driver_open_high else (lo, hi),
            ctrl_open=hand.ctrl_open, ctrl_closed=hand.ctrl_closed, max_opening=hand.max_opening,
        )

    # -- planning -------------------------------------------------------------------------
    def reachable_grasps(self, data, R: np.ndarray, t: np.ndarray, approach_start: float, max_checks: int,
                         keep: int) -> list[int]:
        """Indices of the ranked grasps (``R`` (N, 3, 3), ``t`` (N, 3) [m], world frame) the hand can
        reach, grasp and the start of its approach ``approach_start`` [m] back: a free-floating hand
        reaches every one (``max_checks`` and ``keep`` bound a robot arm's IK checks)."""
        return list(range(len(R)))

    # -- state ----------------------------------------------------------------------------
    def T_world_base(self, data) -> Pose:
        return Pose(data.xmat[self.base_body].reshape(3, 3).copy(), data.xpos[self.base_body].copy())

    def T_world_grasp(self, data) -> Pose:
        return self.T_world_base(data) @ self.T_base_grasp

    def set_target(self, data, T_world_grasp: Pose) -> None:
        """Move the mocap so that the grasp frame is commanded to ``T_world_grasp``."""
        T_world_base = T_world_grasp @ self.T_base_grasp.inverse()
        data.mocap_pos[self.mocap_id] = T_world_base.t
        data.mocap_quat[self.mocap_id] = mat_to_quat_wxyz(T_world_base.R)

    def teleport(self, model, data, T_world_grasp: Pose) -> None:
        """Put mocap and free body at ``T_world_grasp`` at rest (between episodes only)."""
        import mujoco

        self.set_target(data, T_world_grasp)
        T_world_base = T_world_grasp @ self.T_base_grasp.inverse()
        data.qpos[self.base_qpos:self.base_qpos + 3] = T_world_base.t
        data.qpos[self.base_qpos + 3:self.base_qpos + 7] = mat_to_quat_wxyz(T_world_base.R)
        data.qvel[self.base_dof:self.base_dof + 6] = 0.0
        mujoco.mj_forward(model, data)

    def contact_signal(self, model, data, T_command: Pose) -> float:
        """What the robot senses of a push from below while it lowers what it holds, in the unit of
        :meth:`contact_rise`: the floating mount's hand lagging its command upwards [m] (the weld's
        spring is its force sensor), never the object's contacts."""
        return float(self.T_world_grasp(data).t[2] - T_command.t[2])

    def contact_rise(self, config) -> float:
        """How much :meth:`contact_signal` must grow over ``config.contact_window`` to be a
        contact (``envs.place_goal.PlaceConfig``): ``contact_threshold`` [m]."""
        return config.contact_threshold

    def opening(self, data) -> float:
        """Approximate distance between the pads [m]: ``max_opening`` at the driver's open value, 0 at
        its closed one, linear in between (exact for the built-in gripper and the Franka Hand)."""
        q_open, q_closed = self.driver_range
        frac = (data.qpos[self.driver_qpos] - q_open) / (q_closed - q_open)
        return float(self.max_opening * (1.0 - np.clip(frac, 0.0, 1.0)))

    def pad_contacts(self, model, data, geom_filter=None) -> tuple[bool, bool]:
        """Whether the left / right pad touches any geom (or one with ``geom_filter(g)`` True)."""
        hit = [False, False]
        for i in range(data.ncon):
            c = data.contact[i]
            b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
            for side, pad in enumerate(self.pad_bodies):
                if pad in (b1, b2):
                    other = c.geom2 if b1 == pad else c.geom1
                    if not self.gripper_bodies[model.geom_bodyid[other]] and (geom_filter is None or geom_filter(other)):
                        hit[side] = True
        return hit[0], hit[1]
