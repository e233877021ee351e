"""A parallel-jaw gripper built with ``mujoco.MjSpec``: what the scenes get when no MuJoCo
Menagerie 2F-85 is found.

Written from the Robotiq 2F-85's published figures (Robotiq 2F-85/2F-140 instruction manual,
specifications: 85 mm stroke, 20-235 N grip force, 20-150 mm/s closing speed, 0.925 kg) and
from the grasp frame the rest of ``envs`` uses (:mod:`envs.robots.gripper`, :mod:`envs.grasp_sets`) --
not from Menagerie's files. It carries the same names as the Menagerie model where the code
reads them (``gripper/pinch``, ``gripper/left_pad``, ``gripper/right_pad``,
``gripper/fingers_actuator`` with ctrl 0 open .. 255 closed, the driver joint
``gripper/right_driver_joint``), so grasp sets, planning, the executor and the outcome
classes are the same code for both.

Frames (metres; the mount frame is the parent body's frame): z = approach axis (mount ->
fingertips), x = closing axis, y = z cross x. The ``pinch`` site is :data:`PINCH_Z` along z.

Design:
- Two fingers on prismatic (slide) joints, coupled by a joint equality (left = right). Each
  slide axis leans forward by :data:`SLANT`, so the fingertips advance from
  ``envs.robots.geometry.TIP_Z_OPEN`` (open) to ``TIP_Z_CLOSED`` (closed), linearly in the jaw width,
  which is exactly how ``envs.robots.geometry.tip_z`` models the 2F-85's four-bar fingertip path: the
  grasp sets' contact depths and table clearances hold unchanged. The pads stay parallel.
- One actuator on the tendon ``closure`` = sum of the fingers' x travel [m] (0 open .. 2 x
  ``OPEN_HALF_WIDTH`` closed), through a transmission (MuJoCo ``gear``) of
  :data:`SQUEEZE_PER_NEWTON`: a position servo, target ``closure = ctrl / 255 x full``, its
  force clipped to +-``force_limit`` [N] (``envs.robots.geometry.DEFAULT_FORCE_LIMIT`` = 20 N), which
  squeezes the object with ``SQUEEZE_PER_NEWTON x force_limit`` (150 N at 20 N). Why a
  transmission: the force limit is the 2F-85 actuator's (Menagerie's tendon), not the force at
  the pads -- on Menagerie's model 20 N of it squeezes a fixed box with 67 N (10 mm wide), 163 N
  (40 mm) and 176 N (70 mm), inside the real gripper's published 20-235 N; a built-in gripper
  squeezing only 20 N let the pitcher base (held by its handle) swing down in the pads (0/2
  lifted to 10 cm; 2/2 at 150 N). The servo is stiff enough (:data:`SERVO_STIFFNESS`) to reach
  the limit 3 mm short of its target.
- Closing speed: the drive's viscous damping caps it at :data:`CLOSING_SPEED` under the force
  limit (damping c = 2 F cos^2(slant) / v per slide joint, F the squeeze), and the drive's
  reflected inertia (:data:`FINGER_ARMATURE`) keeps that damping stable. Without a cap a jump of
  the command to 255 threw the fingers together at ~10 m/s, through a 10 mm box. Without the
  inertia the damping made held objects chatter: MuJoCo's Euler step applies joint damping
  implicitly, after the contact solve, which then sees a joint h c / m times lighter than the
  damped one (0.8 mm limit cycle at h c / m = 5, objects walking out of the pads; none at 0.7).
- Box pads, 22 mm wide x 37.5 mm long (``envs.robots.geometry.PAD_HALF_Y``, ``PAD_LENGTH``), each split
  into :data:`PAD_SEGMENTS` boxes along the finger so a contact with a mesh gets several points
  (one box-mesh contact has one point, which lets an object pivot about the pad normal);
  friction :data:`PAD_FRICTION`, ``priority=1`` so the pads' contact parameters win over the
  objects'.
- Collision geoms are primitives (group 3) with visual twins (group 2), all inside the
  envelope ``envs.robots.geometry.GRIPPER_BOXES`` that planning checks; every body has ``gravcomp=1``.
"""

from __future__ import annotations

import numpy as np

from envs.robots.geometry import DEFAULT_FORCE_LIMIT, OPEN_HALF_WIDTH, PAD_HALF_Y, PAD_LENGTH, TIP_Z_CLOSED, TIP_Z_OPEN

LABEL = "builtin_parallel_jaw"
PREFIX = "gripper/"
PINCH_Z = 0.1558  # [m] mount -> pinch point, along the approach axis (the 2F-85's grasp frame)
MASS = 0.925  # [kg] published 2F-85 mass: housing 0.725 + 2 x (finger 0.08 + pad 0.02)
CLOSING_SPEED = 0.150  # [m/s] jaw closing speed at the force limit: the published maximum
FULL_CLOSURE = 2 * OPEN_HALF_WIDTH  # [m] closure tendon length when the pads meet
# The slide axes lean forward so the tips move TIP_Z_OPEN -> TIP_Z_CLOSED over a half-stroke.
SLANT = float(np.arctan2(TIP_Z_CLOSED - TIP_Z_OPEN, OPEN_HALF_WIDTH))  # [rad] (~17 deg)
TRAVEL = OPEN_HALF_WIDTH / np.cos(SLANT)  # [m] slide range of each finger
SQUEEZE_PER_NEWTON = 7.5  # [N at the pads per N of actuator force]: 150 N at the 20 N limit
# [N/m] squeeze per metre of closure short of the target: the 150 N limit 3 mm short. The
# stiffness is explicit in MuJoCo's step: k h^2 / m_closure = 5e4 x 0.002^2 / 2.8 kg = 0.07
# (stable below 4), m_closure = (finger + pad + armature) / (2 cos^2 slant).
SERVO_STIFFNESS = 5.0e4
# [kg] per slide joint, the drive's reflected inertia: h c / m = 0.002 s x 1830 N s/m / 5.1 kg
# = 0.7 at the 150 N squeeze (see the module docstring).
FINGER_ARMATURE = 5.0
PAD_FRICTION = (0.7, 0.005, 0.0001)  # sliding, torsional [m], rolling [m]
PAD_SEGMENTS = 2
PAD_THICKNESS = 0.008  # [m] along x (pad + silicone)
# Stiff, critically damped pad contacts: time constant 2 x the 2 ms timestep (the smallest
# MuJoCo keeps stable), impedance 0.95-0.99 within 1 mm.
PAD_SOLREF = (0.004, 1.0)
PAD_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
COUPLING_SOLREF = (0.005, 1.0)  # the left = right equality

_COLORS = {"housing": [0.15, 0.15, 0.15, 1.0], "finger": [0.55, 0.55, 0.58, 1.0], "pad": [0.05, 0.05, 0.05, 1.0]}


def _box(body, name: str, lo, hi, color: str, mass: float = 0.0, **contact) -> None:
    """A collision box (group 3) spanning ``lo .. hi`` [m] in ``body``'s frame, and its visual twin
    (group 2, no contacts, no mass)."""
    import mujoco

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    size, pos = (hi - lo) / 2, (hi + lo) / 2
    box = mujoco.mjtGeom.mjGEOM_BOX
    body.add_geom(name=PREFIX + name, type=box, size=size, pos=pos, group=3, mass=mass,
                  rgba=_COLORS[color], **contact)
    body.add_geom(name=PREFIX + name + "_visual", type=box, size=size, pos=pos, group=2, mass=0.0,
                  contype=0, conaffinity=0, rgba=_COLORS[color])


def _finger(parent, side: str, sign: float, damping: float) -> None:
    """One finger (``side`` = "right" at +x, "left" at -x) on its slanted slide joint; the
    body frame is the grasp frame at q = 0 (open)."""
    import mujoco

    finger = parent.add_body(name=f"{PREFIX}{side}_finger", pos=[0.0, 0.0, PINCH_Z], gravcomp=1.0)
    finger.add_joint(name=f"{PREFIX}{side}_driver_joint", type=mujoco.mjtJoint.mjJNT_SLIDE,
                     axis=[-sign * np.cos(SLANT), 0.0, np.sin(SLANT)], range=[0.0, float(TRAVEL)], limited=1,
                     damping=float(damping), armature=FINGER_ARMATURE, solref_limit=[0.004, 1.0])
    x_in = sign * (OPEN_HALF_WIDTH + PAD_THICKNESS)  # the finger plate's inner face
    x_out = sign * (OPEN_HALF_WIDTH + PAD_THICKNESS + 0.010)
    _box(finger, f"{side}_finger_plate", [min(x_in, x_out), -0.0125, -0.052],
         [max(x_in, x_out), 0.0125, TIP_Z_OPEN], "finger", mass=0.08)
    pad = finger.add_body(name=f"{PREFIX}{side}_pad", gravcomp=1.0)
    x0, x1 = sorted((sign * OPEN_HALF_WIDTH, x_in))
    z_edges = np.linspace(TIP_Z_OPEN - PAD_LENGTH, TIP_Z_OPEN, PAD_SEGMENTS + 1)
    for i in range(PAD_SEGMENTS):
        _box(pad, f"{side}_pad{i + 1}", [x0, -PAD_HALF_Y, z_edges[i]], [x1, PAD_HALF_Y, z_edges[i + 1]], "pad",
             mass=0.02 / PAD_SEGMENTS, friction=list(PAD_FRICTION), condim=3, priority=1,
             solref=list(PAD_SOLREF), solimp=list(PAD_SOLIMP))


def mount_builtin_gripper(spec, parent_body, force_limit: float | None = None) -> None:
    """Build the gripper into ``spec`` on ``parent_body`` (mount frame = the parent's frame),
    names prefixed ``gripper/``; ``force_limit`` [N] clips the actuator (None:
    ``envs.robots.geometry.DEFAULT_FORCE_LIMIT``). Sets elliptic friction cones, which the pads are tuned with
    (as is ``sim.scene.SceneConfig.impratio``'s default 10, which the scene sets)."""
    import mujoco

    force = float(DEFAULT_FORCE_LIMIT if force_limit is None else force_limit)
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    mount = parent_body.add_body(name=PREFIX + "base_mount", gravcomp=1.0)
    # Coupling flange and housing (palm) below the pinch point, inside envs.grasp_sets' palm box.
    mount.add_geom(name=PREFIX + "coupling", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.0375, 0.005, 0],
                   pos=[0, 0, 0.005], group=2, contype=0, conaffinity=0, mass=0.0, rgba=_COLORS["housing"])
    _box(mount, "housing", [-0.0425, -0.0325, 0.0], [0.0425, 0.0325, PINCH_Z - 0.058], "housing", mass=0.725)
    mount.add_site(name=PREFIX + "pinch", pos=[0.0, 0.0, PINCH_Z], size=[0.005, 0, 0], group=5)
    damping = 2 * SQUEEZE_PER_NEWTON * force * np.cos(SLANT) ** 2 / CLOSING_SPEED  # [N s/m] per joint
    _finger(mount, "right", 1.0, damping)
    _finger(mount, "left", -1.0, damping)
    for a in ("right_finger", "right_pad"):
        for b in ("left_finger", "left_pad"):
            spec.add_exclude(bodyname1=PREFIX + a, bodyname2=PREFIX + b)
    spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name=PREFIX + "coupling", name1=PREFIX + "right_driver_joint",
                      name2=PREFIX + "left_driver_joint", data=[0, 1, 0, 0, 0] + [0] * 7, solref=list(COUPLING_SOLREF))
    tendon = spec.add_tendon(name=PREFIX + "closure")
    for side in ("right", "left"):
        tendon.wrap_joint(f"{PREFIX}{side}_driver_joint", float(np.cos(SLANT)))
    # Position servo. In actuator units (length G x closure, force f, G = SQUEEZE_PER_NEWTON):
    # f = k (G FULL ctrl / 255 - G closure) with k = SERVO_STIFFNESS / G^2, so that the squeeze
    # G f = SERVO_STIFFNESS (FULL ctrl / 255 - closure): ctrl 255 targets the pads meeting.
    G = SQUEEZE_PER_NEWTON
    spec.add_actuator(name=PREFIX + "fingers_actuator", target=PREFIX + "closure",
                      trntype=mujoco.mjtTrn.mjTRN_TENDON, gear=[G, 0, 0, 0, 0, 0],
                      gaintype=mujoco.mjtGain.mjGAIN_FIXED,
                      gainprm=[SERVO_STIFFNESS * FULL_CLOSURE / (G * 255.0)] + [0] * 9,
                      biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=[0, -SERVO_STIFFNESS / G ** 2, 0] + [0] * 7,
                      ctrlrange=[0.0, 255.0], ctrllimited=1, forcerange=[-force, force], forcelimited=1)
