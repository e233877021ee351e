"""The 2F-85 gripper -- MuJoCo Menagerie's Robotiq 2F-85, or the built-in parallel jaw of
:mod:`envs.robots.builtin_gripper` when no Menagerie copy is found -- on a free-floating 6-DoF base or
on a robot's flange, and the ids the controllers read from a compiled model.

Which model: :func:`resolve_gripper` (``"auto"``: an explicit Menagerie path,
``$MENAGERIE_ROOT``, the ``mujoco_menagerie`` package, then the built-in gripper with one
warning saying so; ``"menagerie"``: Menagerie or an error; ``"builtin"``). Both carry the
names :class:`GripperHandles` reads, so everything downstream is the same code.

A gripper parented to a mocap body cannot lift (mocap bodies have no velocity, the pads
slide), so the gripper hangs from its own free body ``gripper_base``, welded to the mocap
body ``gripper_mocap`` with a soft weld (solref 0.01 1). Moving the mocap drags the gripper;
its contacts then see real velocities. Gripper bodies get ``gravcomp=1`` so the weld only
carries accelerations (without it the 1 kg gripper sags ~2 mm under the soft weld).

Frames (all metres, MuJoCo quaternions (w, x, y, z)):
- ``base``: the free body, which is the 2F-85's ``base_mount`` parent frame.
- ``grasp``: origin at the ``pinch`` site (between the pads), z = approach axis (from the
  palm towards the fingertips), x = closing axis (the fingers move along +-x), y = z cross x.
  In the Menagerie model the pinch site is 0.1558 m along the mount's +z and the fingers
  close along the mount's x axis, so ``R_base_grasp = I`` and ``t_base_grasp = (0, 0, d)``,
  with d read from the compiled model.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from envs.errors import EnvConfigError, MenagerieNotFoundError
from envs.robots.menagerie import MENAGERIE_ENV_VAR, ROBOTIQ_2F85, resolve_robot_folder
from sim.camera import mat_to_quat_wxyz
from sim.pose import Pose

PREFIX = "gripper/"
MOCAP_BODY = "gripper_mocap"
BASE_BODY = "gripper_base"
WELD_NAME = "gripper_weld"
ACTUATOR = PREFIX + "fingers_actuator"
PINCH_SITE = PREFIX + "pinch"
PAD_BODIES = (PREFIX + "left_pad", PREFIX + "right_pad")
CTRL_OPEN, CTRL_CLOSED = 0.0, 255.0  # fingers_actuator ctrlrange (0 open .. 255 closed)
MAX_OPENING = 0.085  # [m] 2F-85 stroke
# Weld softness: time constant 0.01 s, critically damped (the prototype's value).
WELD_SOLREF = (0.01, 1.0)
DRIVER_JOINT = PREFIX + "right_driver_joint"  # its range runs from open to closed
GRIPPER_CHOICES = ("auto", "menagerie", "builtin")  # WorldConfig.gripper, --gripper-source: where its model comes from
ROBOT_CHOICES = ("2f85", "panda")  # WorldConfig.robot (and records' robot): the floating gripper, or the Panda carrying it
# t6d bench --robot: the word a user says -> WorldConfig.robot ("2f85" stays the records' word for the floating hand)
ROBOT_WORDS = {"floating": "2f85", "panda": "panda"}
GRIPPER_MODELS = ("2f85",)  # t6d bench --gripper: the gripper's model, whatever the robot carrying it
MENAGERIE_LABEL = "robotiq_2f85 (Menagerie)"

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GripperModel:
    """The gripper a scene gets: ``kind`` ``"menagerie"`` (its ``folder``) or ``"builtin"``."""

    kind: str
    folder: Path | None = None

    @property
    def label(self) -> str:
        """The name records and reports carry: ``robotiq_2f85 (Menagerie)`` or ``builtin_parallel_jaw``."""
        from envs.robots.builtin_gripper import LABEL

        return MENAGERIE_LABEL if self.kind == "menagerie" else LABEL


def resolve_gripper(choice: str = "auto", menagerie_path: str | os.PathLike | None = None) -> GripperModel:
    """The gripper for ``choice`` (one of :data:`GRIPPER_CHOICES`).

    ``"auto"``: Menagerie's 2F-85 when :func:`envs.robots.menagerie.resolve_robot_folder` finds it
    (explicit path, ``$MENAGERIE_ROOT``, the ``mujoco_menagerie`` package), else the built-in
    gripper, with one warning saying so. ``"menagerie"``: raises
    :class:`envs.errors.MenagerieNotFoundError` when not found. ``"builtin"``: never looks.
    """
    if choice not in GRIPPER_CHOICES:
        raise EnvConfigError(f"gripper must be one of {GRIPPER_CHOICES}, found {choice!r}")
    if choice == "builtin":
        return GripperModel("builtin")
    try:
        return GripperModel("menagerie", resolve_robot_folder(ROBOTIQ_2F85, menagerie_path))
    except MenagerieNotFoundError:
        if choice == "menagerie":
            raise
    log.warning("no MuJoCo Menagerie Robotiq 2F-85 found: using the built-in parallel-jaw gripper "
                "(set %s=/path/to/mujoco_menagerie for Menagerie's)", MENAGERIE_ENV_VAR)
    return GripperModel("builtin")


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
    """Attach ``gripper`` (names prefixed ``gripper/``) to ``parent_body`` at its origin.

    Menagerie's 2F-85 (``base_mount``): ``gravcomp=1`` on its bodies, elliptic friction cones
    (``attach`` does not carry the child's ``<option>`` over; its impratio 10, Menagerie's "for
    better noslip", is ``sim.scene.SceneConfig.impratio``'s default, which the scene sets), and ``force_limit`` [N] overriding the tendon
    actuator's +-5 N ``forcerange`` (None keeps Menagerie's value). The built-in gripper:
    :func:`envs.robots.builtin_gripper.mount_builtin_gripper`.
    """
    import mujoco

    if gripper.kind == "builtin":
        from envs.robots.builtin_gripper import mount_builtin_gripper

        mount_builtin_gripper(spec, parent_body, force_limit)
        return
    child = mujoco.MjSpec.from_file(str(Path(gripper.folder) / "2f85.xml"))
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    parent_body.add_frame().attach_body(child.body("base_mount"), PREFIX, "")
    for b in spec.bodies:
        if b.name.startswith(PREFIX):
            b.gravcomp = 1.0
    if force_limit is not None:
        spec.actuator(ACTUATOR).forcerange = [-force_limit, force_limit]


@dataclass
class GripperHandles:
    """Ids into a compiled model with a floating gripper (see :func:`add_floating_gripper`) or
    one on a flange. ``opening`` maps the driver joint linearly from its range's start (open)
    to its end (closed): 0..0.8 rad on Menagerie's 2F-85, 0..``TRAVEL`` m on the built-in one."""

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

    @classmethod
    def from_model(cls, model, data, base_body: str = BASE_BODY) -> GripperHandles:
        """Ids of the 2F-85 mounted on ``base_body`` (the floating base, or a robot's flange
        body); mocap and free-joint fields are -1 when the base has neither."""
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
        # The pinch site's own axes are the Menagerie ``base`` body's (rotated -90 deg about z);
        # the grasp frame keeps only its position and takes the mount's axes (x = closing).
        t = (T_world_base.inverse() @ T_world_pinch).t
        driver = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, DRIVER_JOINT)
        return cls(
            mocap_id=int(model.body_mocapid[mocap]) if mocap >= 0 else -1, base_body=base,
            base_qpos=int(model.jnt_qposadr[jnt]) if free else -1, base_dof=int(model.jnt_dofadr[jnt]) if free else -1,
            actuator=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, ACTUATOR),
            pinch_site=site, gripper_bodies=gripper, pad_bodies=(bid(PAD_BODIES[0]), bid(PAD_BODIES[1])),
            driver_qpos=int(model.jnt_qposadr[driver]), T_base_grasp=Pose(np.eye(3), t),
            driver_range=(float(model.jnt_range[driver, 0]), float(model.jnt_range[driver, 1])),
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
        """Approximate distance between the pads [m]: ``MAX_OPENING`` at the driver range's open
        end, 0 at its closed end, linear in between (exact for the built-in gripper)."""
        q_open, q_closed = self.driver_range
        frac = (data.qpos[self.driver_qpos] - q_open) / (q_closed - q_open)
        return float(MAX_OPENING * (1.0 - np.clip(frac, 0.0, 1.0)))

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
