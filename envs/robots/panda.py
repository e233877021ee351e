"""The Franka Panda (MuJoCo Menagerie) attached to a scene spec -- ``panda.xml`` with its own hand, or
``panda_nohand.xml`` with a gripper of :mod:`envs.robots.gripper` on its flange (what the envs use: the
2F-85, or the Franka Hand mounted as ``panda.xml`` mounts it, with the grasp sets of that gripper) --
and differential inverse kinematics on MuJoCo's Jacobians with the joint limits respected.

Frames: the Panda's base (``link0``) stands at ``T_world_base`` (z up). With its own hand the
tool frame is 0.1034 m along the hand's z axis, between the fingertips (site ``panda/tcp``; z =
approach axis, the fingers close along the hand's y axis). With the 2F-85 (``panda_nohand.xml``,
the gripper on the ``attachment`` body) the tool frame is the gripper's grasp frame of
:mod:`envs.robots.gripper` (pinch point, x = closing axis, z = approach axis).
Joint angles in radians. The Menagerie joints carry position actuators (``actuator1..7``:
PD servos whose ctrl is the joint target) and ``actuator8`` for the fingers (0 closed .. 255
open, i.e. the reverse of the 2F-85's convention).

IK (damped least squares, e.g. Buss, "Introduction to Inverse Kinematics with Jacobian
Transpose, Pseudoinverse and Damped Least Squares methods", 2004):
``dq = J^T (J J^T + lambda^2 I)^-1 e`` with ``e`` the 6D pose error (position [m], rotation
vector [rad]) of the tool site, repeated with ``q <- clip(q + step * dq, q_min, q_max)``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from envs.robots.gripper import ROBOTIQ_2F85_MODEL, GripperHandles, GripperModel, HandModel, mount_gripper, resolve_gripper
from envs.robots.menagerie import FRANKA_PANDA, resolve_robot_folder
from sim.camera import mat_to_quat_wxyz
from sim.pose import Pose

PREFIX = "panda/"
TCP_SITE = PREFIX + "tcp"
ARM_JOINTS = tuple(f"{PREFIX}joint{i}" for i in range(1, 8))
HOME = np.array([0.0, 0.0, 0.0, -1.57079, 0.0, 1.57079, -0.7853])  # Menagerie's "home" keyframe [rad]
TCP_OFFSET = 0.1034  # [m] hand origin -> between the fingertips
HAND_BODY, FLANGE_BODY = PREFIX + "hand", PREFIX + "attachment"


def add_panda(spec, T_world_base: Pose, menagerie_path: str | os.PathLike | None = None) -> None:
    """Attach Menagerie's ``panda.xml`` (arm + hand) at ``T_world_base`` and add the tool site."""
    import mujoco

    folder = resolve_robot_folder(FRANKA_PANDA, menagerie_path)
    child = mujoco.MjSpec.from_file(str(folder / "panda.xml"))
    frame = spec.worldbody.add_frame(pos=T_world_base.t, quat=mat_to_quat_wxyz(T_world_base.R))
    frame.attach_body(child.body("link0"), PREFIX, "")
    spec.body(PREFIX + "hand").add_site(name=TCP_SITE, pos=[0.0, 0.0, TCP_OFFSET], size=[0.005, 0, 0], group=5)


@dataclass(frozen=True)
class IKConfig:
    """damping: lambda [m]; step: fraction of dq applied per iteration; tolerances [m] / [rad]."""

    damping: float = 0.05
    step: float = 0.5
    max_iterations: int = 200
    pos_tolerance: float = 1e-3
    rot_tolerance: float = np.deg2rad(0.5)
    max_dq: float = 0.2  # [rad] per iteration


class PandaIK:
    """Differential IK over the 7 arm joints of a compiled model, for a tool frame fixed to
    ``body`` at ``T_body_tool`` (default: the own hand's fingertip centre)."""

    def __init__(self, model, config: IKConfig = IKConfig(), body: str = HAND_BODY,
                 T_body_tool: Pose | None = None) -> None:
        import mujoco

        self.m, self.cfg = model, config
        self.body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        self.T_body_tool = T_body_tool if T_body_tool is not None else Pose(np.eye(3), [0.0, 0.0, TCP_OFFSET])
        jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in ARM_JOINTS]
        self.qadr = np.array([model.jnt_qposadr[j] for j in jids])
        self.dadr = np.array([model.jnt_dofadr[j] for j in jids])
        self.lo, self.hi = model.jnt_range[jids, 0].copy(), model.jnt_range[jids, 1].copy()
        self.actuators = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{PREFIX}actuator{i}")
                                   for i in range(1, 8)])
        self._scratch = mujoco.MjData(model)

    def tcp_pose(self, data) -> Pose:
        """The tool frame in the world (needs the kinematics of ``data`` computed)."""
        return Pose(data.xmat[self.body].reshape(3, 3).copy(), data.xpos[self.body].copy()) @ self.T_body_tool

    def error(self, data, T_target: Pose) -> np.ndarray:
        """(6,) [position error (m), rotation vector error (rad)] of the tool site, world frame."""
        from scipy.spatial.transform import Rotation

        T = self.tcp_pose(data)
        return np.concatenate([T_target.t - T.t, Rotation.from_matrix(T_target.R @ T.R.T).as_rotvec()])

    def solve(self, data, T_target: Pose, q0: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """Joint angles (7,) [rad] within the limits reaching ``T_target`` from ``q0`` (default:
        the current ones), and whether the tolerances were met. ``data`` is not modified."""
        import mujoco

        m, d, cfg = self.m, self._scratch, self.cfg
        d.qpos[:] = data.qpos
        if q0 is not None:
            d.qpos[self.qadr] = q0
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        ok = False
        for _ in range(cfg.max_iterations):
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            e = self.error(d, T_target)
            if np.linalg.norm(e[:3]) < cfg.pos_tolerance and np.linalg.norm(e[3:]) < cfg.rot_tolerance:
                ok = True
                break
            mujoco.mj_jac(m, d, jacp, jacr, self.tcp_pose(d).t, self.body)
            J = np.vstack([jacp, jacr])[:, self.dadr]  # [6, 7]
            dq = J.T @ np.linalg.solve(J @ J.T + cfg.damping ** 2 * np.eye(6), e)
            dq = np.clip(cfg.step * dq, -cfg.max_dq, cfg.max_dq)
            d.qpos[self.qadr] = np.clip(d.qpos[self.qadr] + dq, self.lo, self.hi)
        return d.qpos[self.qadr].copy(), ok

    def command(self, data, q: np.ndarray) -> None:
        """Send joint targets (clipped to the limits) to the position actuators."""
        data.ctrl[self.actuators] = np.clip(q, self.lo, self.hi)


def add_panda_carrying(spec, T_world_base: Pose, menagerie_path: str | os.PathLike | None = None,
                       force_limit: float | None = None, gripper: GripperModel | None = None) -> None:
    """Attach Menagerie's ``panda_nohand.xml`` at ``T_world_base`` and ``gripper`` on its flange
    (:func:`envs.robots.gripper.mount_gripper`; None: ``resolve_gripper("auto", menagerie_path)``, the 2F-85).
    The flange (``attachment``) is where ``panda.xml`` carries its hand, so the Franka Hand sits as on
    the real arm.
    The Panda itself has no built-in fallback: without Menagerie this raises
    :class:`envs.errors.MenagerieNotFoundError`.

    Gravity compensation (``gravcomp=1``) on the arm and gripper bodies, as the real arm's
    controller does, so the joint servos track without a steady droop; implicitfast
    integration for the stiff servos (Menagerie's own setting)."""
    import mujoco

    folder = resolve_robot_folder(FRANKA_PANDA, menagerie_path)
    arm = mujoco.MjSpec.from_file(str(folder / "panda_nohand.xml"))
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # before attach: no option conflict
    frame = spec.worldbody.add_frame(pos=T_world_base.t, quat=mat_to_quat_wxyz(T_world_base.R))
    frame.attach_body(arm.body("link0"), PREFIX, "")
    mount_gripper(spec, spec.body(FLANGE_BODY), gripper or resolve_gripper("auto", menagerie_path), force_limit)
    for b in spec.bodies:
        if b.name.startswith(PREFIX):
            b.gravcomp = 1.0


@dataclass
class PandaHandles(GripperHandles):
    """A gripper on the Panda: the same ids and grasp frame as the floating gripper's, but
    ``set_target`` / ``teleport`` go through the arm's IK and joint servos."""

    ik: PandaIK | None = None  # tracking: few iterations per control step, warm-started
    plan_ik: PandaIK | None = None  # planning: full solves from the home posture

    @classmethod
    def from_model(cls, model, data, base_body: str = FLANGE_BODY, hand: HandModel = ROBOTIQ_2F85_MODEL) -> PandaHandles:
        h = GripperHandles.from_model(model, data, base_body, hand)
        fields = {f: getattr(h, f) for f in h.__dataclass_fields__}
        return cls(**fields, ik=PandaIK(model, IKConfig(max_iterations=30), base_body, h.T_base_grasp),
                   plan_ik=PandaIK(model, IKConfig(), base_body, h.T_base_grasp))

    def set_target(self, data, T_world_grasp: Pose) -> None:
        """Joint targets from IK (warm-started at the current joints) for ``T_world_grasp``;
        an unreachable pose gets the nearest solution inside the joint limits."""
        q, _ = self.ik.solve(data, T_world_grasp)
        self.ik.command(data, q)

    def contact_signal(self, model, data, T_command: Pose) -> float:
        """The upward force [N] the arm's joints say the world pushes its hand with -- what Franka's
        external-wrench estimate reports: the arm's actuator torques less gravity and Coriolis
        (``qfrc_bias``) are ``-J^T F`` at rest, solved for F through the pinch site's translational
        Jacobian (least squares). The arm's stiff servos let the hand lag only ~1 mm per 0.2 s while
        it pushes an object into the table, which the floating mount's lag signal missed."""
        import mujoco

        jacp = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jacp, None, self.pinch_site)
        dofs = self.ik.dadr
        tau = (data.qfrc_actuator - data.qfrc_bias)[dofs]
        F = np.linalg.lstsq(jacp[:, dofs].T, tau, rcond=None)[0]
        return float(-F[2])

    def contact_rise(self, config) -> float:
        """``config.contact_force`` [N] (``envs.place_goal.PlaceConfig``)."""
        return config.contact_force

    def reachable(self, data, T_world_grasp: Pose, q0: np.ndarray | None = None) -> bool:
        """Whether IK from ``q0`` (default: the home posture) reaches the pose within tolerance."""
        return self.plan_ik.solve(data, T_world_grasp, HOME if q0 is None else q0)[1]

    def reachable_grasps(self, data, R: np.ndarray, t: np.ndarray, approach_start: float, max_checks: int,
                         keep: int) -> list[int]:
        """The first ``keep`` ranked grasps whose pose and approach start (``approach_start`` [m]
        back along the approach) IK reaches from the home posture, among the ``max_checks`` best."""
        out = []
        for i in range(min(len(R), max_checks)):
            if self.reachable(data, Pose(R[i], t[i])) and self.reachable(data, Pose(R[i], t[i] - approach_start * R[i][:, 2])):
                out.append(i)
                if len(out) == keep:
                    break
        return out

    def teleport(self, model, data, T_world_grasp: Pose | None) -> None:
        """Put the arm at rest in the IK solution for ``T_world_grasp`` from the home posture
        (None: the home posture itself), servos commanded there (between episodes only)."""
        import mujoco

        q = HOME.copy() if T_world_grasp is None else self.plan_ik.solve(data, T_world_grasp, HOME)[0]
        data.qpos[self.ik.qadr] = q
        data.qvel[self.ik.dadr] = 0.0
        self.ik.command(data, q)
        mujoco.mj_forward(model, data)
