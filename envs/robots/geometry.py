"""The Robotiq 2F-85 in its grasp (pinch) frame: x along the closing direction, z along the
approach, origin between the pads; lengths [m], forces [N]. Measured on Menagerie's model
(ctrl 0 = open); the built-in parallel jaw (:mod:`envs.robots.builtin_gripper`) is made to the
same figures, and the grasp sets (:mod:`envs.grasp_sets`) check clearance against them.
"""

from __future__ import annotations

import numpy as np

# -- the 2F-85 in its grasp frame [m], measured on the Menagerie model (ctrl 0 = open) ------
OPEN_HALF_WIDTH = 0.0426  # inner pad faces at x = +-42.6 mm when open (85 mm stroke)
PAD_HALF_Y = 0.011  # pad boxes are 22 mm wide (y)
PAD_LENGTH = 0.0375  # along z
TIP_Z_OPEN, TIP_Z_CLOSED = 0.0046, 0.0177  # fingertip z: the pads swing forward while closing
# (x_min, x_max) on |x|, |y| max, (z_min, z_max): the gripper volume an object must not enter
# when the gripper arrives open along +z (swept from z = -inf).
GRIPPER_BOXES = (
    ((OPEN_HALF_WIDTH, 0.075), 0.0135, (-1.0, TIP_Z_OPEN)),  # open fingers and followers
    ((0.0, 0.075), 0.0195, (-1.0, -0.034)),  # spring links / couplers (inner edge 7 mm)
    ((0.0, 0.0425), 0.0375, (-1.0, -0.055)),  # palm (base)
)


def tip_z(width: np.ndarray) -> np.ndarray:
    """Fingertip z [m] in the grasp frame when the jaws are ``width`` [m] apart (linear fit)."""
    frac = np.clip(np.asarray(width) / (2 * OPEN_HALF_WIDTH), 0.0, 1.0)
    return TIP_Z_CLOSED + (TIP_Z_OPEN - TIP_Z_CLOSED) * frac


# The tendon actuator's force limit [N]. Menagerie's +-5 N let the 0.6-1.1 kg objects (mustard,
# drill, bleach) slide out in 8 of 10 probe lifts; with 10 N they held in 10/10, but the
# pitcher base -- held only by its handle, 81 mm or more off its centre of mass -- swung in
# the pads (centre of mass 98 mm up after the 150 mm lift, 0/20); 20 N holds it. This is the
# limit of the actuator, not the force at the pads: through the 2F-85's linkage Menagerie's model
# squeezes 67-176 N across the stroke at 20 N (measured on a fixed box), inside the real
# gripper's published 20-235 N; the built-in gripper's transmission gives 150 N (envs.robots.builtin_gripper).
DEFAULT_FORCE_LIMIT = 20.0
