"""The Robotiq 2F-85 (MuJoCo Menagerie) on a free-floating 6-DoF base.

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

import os
from dataclasses import dataclass

import numpy as np

from envs.menagerie import ROBOTIQ_2F85, resolve_robot_folder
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


def add_floating_2f85(spec, T_world_base: Pose, menagerie_path: str | os.PathLike | None = None,
                      force_limit: float | None = None) -> None:
    """Attach the 2F-85 to ``spec`` on a free body welded to a mocap body, both at ``T_world_base``.

    Also sets the options the 2F-85 needs and that ``attach`` does not carry over from the
    child's ``<option>``: elliptic friction cones and impratio 10 (Menagerie: "for better
    noslip"). ``force_limit`` [N] overrides the tendon actuator's +-5 N ``forcerange``
    (None keeps Menagerie's value).
    """
    import mujoco

    quat = mat_to_quat_wxyz(T_world_base.R)
    spec.worldbody.add_body(name=MOCAP_BODY, mocap=True, pos=T_world_base.t, quat=quat)
    base = spec.worldbody.add_body(name=BASE_BODY, pos=T_world_base.t, quat=quat, gravcomp=1.0)
    base.add_freejoint(name="gripper_free")
    # A small inertia of its own keeps the free body well conditioned before the mount's mass.
    base.add_geom(name="gripper_base_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01, 0, 0],
                  contype=0, conaffinity=0, group=4, mass=0.05)
    mount_2f85(spec, base, menagerie_path, force_limit)
    weld = spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, name=WELD_NAME, name1=MOCAP_BODY, name2=BASE_BODY,
                             objtype=mujoco.mjtObj.mjOBJ_BODY, solref=list(WELD_SOLREF))
    # Explicit data: MjSpec's default is not the XML default (relpose from qpos0) -- it left a
    # 1 m offset. Layout: anchor (3), relpose pos (3), relpose quat wxyz (4), torquescale, 1.
    weld.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 1], dtype=np.float64)


def mount_2f85(spec, parent_body, menagerie_path: str | os.PathLike | None = None,
               force_limit: float | None = None) -> None:
    """Attach Menagerie's 2F-85 (``base_mount``, names prefixed ``gripper/``) to ``parent_body``
    at its origin, with ``gravcomp=1`` on its bodies, the scene options it needs (elliptic
    cones, impratio 10: ``attach`` does not carry the child's ``<option>`` over) and an
    optional tendon force limit [N]."""
    import mujoco

    folder = resolve_robot_folder(ROBOTIQ_2F85, menagerie_path)
    child = mujoco.MjSpec.from_file(str(folder / "2f85.xml"))
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    parent_body.add_frame().attach_body(child.body("base_mount"), PREFIX, "")
    for b in spec.bodies:
        if b.name.startswith(PREFIX):
            b.gravcomp = 1.0
    if force_limit is not None:
        spec.actuator(ACTUATOR).forcerange = [-force_limit, force_limit]


@dataclass
class GripperHandles:
    """Ids into a compiled model with a floating 2F-85 (see :func:`add_floating_2f85`)."""

    mocap_id: int
    base_body: int
    base_qpos: int  # qpos address of the free joint (7 values: pos, quat wxyz)
    base_dof: int  # qvel address (6 values)
    actuator: int
    pinch_site: int
    gripper_bodies: np.ndarray  # bool (nbody,): True for the gripper's bodies
    pad_bodies: tuple[int, int]
    driver_qpos: int  # right driver joint (0 open .. 0.8 closed) [rad]
    T_base_grasp: Pose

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
        driver = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, PREFIX + "right_driver_joint")
        return cls(
            mocap_id=int(model.body_mocapid[mocap]) if mocap >= 0 else -1, base_body=base,
            base_qpos=int(model.jnt_qposadr[jnt]) if free else -1, base_dof=int(model.jnt_dofadr[jnt]) if free else -1,
            actuator=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, ACTUATOR),
            pinch_site=site, gripper_bodies=gripper, pad_bodies=(bid(PAD_BODIES[0]), bid(PAD_BODIES[1])),
            driver_qpos=int(model.jnt_qposadr[driver]), T_base_grasp=Pose(np.eye(3), t),
        )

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

    def opening(self, data) -> float:
        """Approximate distance between the pads [m]: linear in the driver angle (0..0.8 rad)."""
        return float(MAX_OPENING * (1.0 - np.clip(data.qpos[self.driver_qpos] / 0.8, 0.0, 1.0)))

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
