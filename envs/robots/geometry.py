"""The grippers in their grasp (pinch) frame: x along the closing direction, z along the approach,
origin between the pads; lengths [m], forces [N]. One :class:`HandGeometry` per gripper model,
measured on its Menagerie model (fingers open); the grasp sets (:mod:`envs.grasp_sets`), the
planner's collision test among neighbours (:mod:`envs.obstacles`) and the tray (:mod:`envs.tray`)
read the geometry of the hand a world carries, so each gripper has its own grasps and width limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# (|x| range, |y| max, (z_min, z_max)): a box an object must not enter when the gripper arrives
# open along +z (swept from z = -inf); |x| 0 means the box spans the closing axis.
Box = tuple[tuple[float, float], float, tuple[float, float]]


@dataclass(frozen=True)
class HandGeometry:
    """A parallel gripper's planning geometry in its grasp frame [m].

    open_half_width: the pads' inner faces at x = +-this when open (half the stroke).
    pad_half_y: half the pads' width across the closing axis (y).
    pad_length: the pads' length along the approach (z), back from the fingertip.
    tip_z_open, tip_z_closed: fingertip z when open and when closed; they differ for a linkage
        whose fingertips swing forward while closing (the 2F-85), not for sliding fingers.
    boxes: the gripper's volume (fingers, linkage, palm) as :data:`Box` es.
    back_z: the back end of the gripper (its mount) along z.
    """

    name: str  # the --gripper word
    title: str  # how messages name it
    open_half_width: float
    pad_half_y: float
    pad_length: float
    tip_z_open: float
    tip_z_closed: float
    boxes: tuple[Box, ...]
    back_z: float

    def shape_key(self) -> str:
        """The figures that shape a grasp set (not the names), for its cache key."""
        return repr((self.open_half_width, self.pad_half_y, self.pad_length, self.tip_z_open, self.tip_z_closed,
                     self.boxes, self.back_z))

    @property
    def stroke(self) -> float:
        """The widest object the pads open around [m]."""
        return 2 * self.open_half_width

    def tip_z(self, width: np.ndarray) -> np.ndarray:
        """Fingertip z [m] when the jaws are ``width`` [m] apart (linear between open and closed)."""
        frac = np.clip(np.asarray(width) / (2 * self.open_half_width), 0.0, 1.0)
        return self.tip_z_closed + (self.tip_z_open - self.tip_z_closed) * frac

    @property
    def finger_half_y(self) -> float:
        """The fingers' half width across the closing axis (the first box's) [m]."""
        return self.boxes[0][1]

    @property
    def finger_outer_x(self) -> float:
        """The open fingers' outer faces (the first box's) [m]."""
        return self.boxes[0][0][1]


# The Robotiq 2F-85, measured on Menagerie's model (ctrl 0 = open): pads 22 mm wide, 37.5 mm long,
# their inner faces 42.6 mm off the axis when open (85 mm stroke); the four-bar linkage swings the
# fingertips 13 mm forward as they close.
ROBOTIQ_2F85 = HandGeometry(
    name="2f85", title="2F-85", open_half_width=0.0426, pad_half_y=0.011, pad_length=0.0375, tip_z_open=0.0046, tip_z_closed=0.0177,
    boxes=(((0.0426, 0.075), 0.0135, (-1.0, 0.0046)),  # open fingers and followers
           ((0.0, 0.075), 0.0195, (-1.0, -0.034)),  # spring links / couplers (inner edge 7 mm)
           ((0.0, 0.0425), 0.0375, (-1.0, -0.055))),  # palm (base)
    back_z=-0.16)

# The Franka Hand (Menagerie's franka_emika_panda/hand.xml), the grasp frame at Franka's tool centre
# point 0.1034 m along the hand's z axis, x along the hand's y axis (the fingers slide along it):
# fingertip pads 17 x 17 mm (their inner faces 40 mm off the axis when open: the 80 mm stroke, 2 x 40),
# the finger meshes reaching 8.9 mm beyond the pinch and 66.3 mm out, 21 mm wide; the hand's body
# +-104 mm along the closing axis, +-31.6 mm across it, ending 37.4 mm behind the pinch; the back
# of the hand (the flange) 129 mm behind it. Rigid sliding fingers: the fingertips do not swing.
FRANKA_HAND = HandGeometry(
    name="franka_hand", title="Franka Hand", open_half_width=0.040, pad_half_y=0.0085, pad_length=0.0179, tip_z_open=0.0089,
    tip_z_closed=0.0089,
    boxes=(((0.040, 0.0663), 0.0105, (-1.0, 0.0089)),  # the open fingers
           ((0.0, 0.1040), 0.0316, (-1.0, -0.0374))),  # the hand's body
    back_z=-0.1293)

HANDS: dict[str, HandGeometry] = {h.name: h for h in (ROBOTIQ_2F85, FRANKA_HAND)}

# The 2F-85's figures by name: the built-in parallel jaw (envs.robots.builtin_gripper) is made to them.
OPEN_HALF_WIDTH = ROBOTIQ_2F85.open_half_width
PAD_HALF_Y = ROBOTIQ_2F85.pad_half_y
PAD_LENGTH = ROBOTIQ_2F85.pad_length
TIP_Z_OPEN, TIP_Z_CLOSED = ROBOTIQ_2F85.tip_z_open, ROBOTIQ_2F85.tip_z_closed

# The 2F-85's tendon actuator's force limit [N]. Menagerie's +-5 N let the 0.6-1.1 kg objects (mustard,
# drill, bleach) slide out in 8 of 10 probe lifts; with 10 N they held in 10/10, but the
# pitcher base -- held only by its handle, 81 mm or more off its centre of mass -- swung in
# the pads (centre of mass 98 mm up after the 150 mm lift, 0/20); 20 N holds it. This is the
# limit of the actuator, not the force at the pads: through the 2F-85's linkage Menagerie's model
# squeezes 67-176 N across the stroke at 20 N (measured on a fixed box), inside the real
# gripper's published 20-235 N; the built-in gripper's transmission gives 150 N (envs.robots.builtin_gripper).
DEFAULT_FORCE_LIMIT = 20.0

# The Franka Hand's grasp force per finger [N]: the real hand's continuous force, 70 N (140 N peak;
# Franka Emika, "Panda: Datasheet", Franka Hand). Menagerie's hand.xml drives both fingers through
# one position servo of 100 N/m on their mean opening, which squeezes ~1.5 N per finger on a 60 mm
# object (a known limitation of that model); envs.robots.gripper sets its servo so a closed hand
# squeezes this force at any width.
FRANKA_GRIP_FORCE = 70.0
