"""The wrist camera: an RGB-D camera on the gripper, looking along its approach axis.

The sensor is an Intel RealSense D405 (the D400 family's short-range camera made for wrists;
datasheet 337029, rev. 017: depth FOV 87 x 58 deg at 16:9, ideal range 7-50 cm), in its 640 x 480
stream: a 4:3 window of its 1280 x 800 imager scaled by 0.6, so fx = fy = 0.6 x 650 px = 390 px
(HFOV 78.7 deg, VFOV 63.2 deg), the principal point at the image centre; by default binned 2 x 2
to 320 x 240 (``WRIST_IMAGES``). Its depth noise is
``sim.depth_noise.D405`` (Intel's stereo RMS formula, nothing nearer than 7 cm).

The mounts, in the grasp (pinch) frame of ``envs.robots.gripper`` (x = closing axis, z = approach
axis, origin between the pads; metres), one per gripper model; each looks at the point 10 cm
beyond the pinch point, image x along the closing axis, so an object stays in view from the start
of the approach (20 cm away) until the pads close on it:
- the 2F-85: 13 cm behind the pinch point and 7 cm off the approach axis along y (clear of the
  fingers, which move along x), as a D405 bracket on the 2F-85's coupling does (14.5 cm from the
  object at closing, inside the D405's range);
- the Franka Hand: 9 cm behind the pinch point, 6 cm off the axis along y -- on the hand's broad
  face (31.6 mm off the axis) with the camera's 23 mm depth, beside the fingers' base, as the
  D405 brackets for the Franka Hand sit (10.8 cm from the object at closing).
A mount is fixed to the gripper, so it serves the floating mount and the Panda's flange alike: both
robots give the grasp frame's pose (``GripperHandles.T_world_grasp`` / ``PandaHandles``).
"""

from __future__ import annotations

import numpy as np

from envs.errors import EnvConfigError
from sim.camera import Intrinsics
from sim.depth_noise import D405, D405_FOCAL_PX, DepthNoiseConfig
from sim.pose import Pose

D405_INTRINSICS = Intrinsics(640, 480, fx=D405_FOCAL_PX, fy=D405_FOCAL_PX, cx=319.5, cy=239.5)
# The wrist images a closed loop renders, by size: the 640 x 480 stream, or the same binned 2 x 2
# (320 x 240; the default: a closed loop renders a frame every 0.1 s, and at full size rendering
# took 66 % of an oracle episode's wall time, docs/closed_loop.md). Depth noise is the 640 x 480
# stream's either way (binning averages, it does not add noise).
WRIST_IMAGES: dict[str, Intrinsics] = {
    "640x480": D405_INTRINSICS,
    "320x240": Intrinsics(320, 240, fx=D405_FOCAL_PX / 2, fy=D405_FOCAL_PX / 2, cx=159.5, cy=119.5),
}
DEFAULT_WRIST_IMAGE = "320x240"
WRIST_DEPTH_NOISE: DepthNoiseConfig = D405

_LOOK_AT = np.array([0.0, 0.0, 0.10])  # [m] in the grasp frame


def _mount(lens: tuple[float, float, float]) -> Pose:
    """OpenCV ``T_grasp_cam`` of a lens at ``lens`` [m]: optical axis to ``_LOOK_AT``, image x = grasp x."""
    lens = np.asarray(lens, dtype=float)
    z = _LOOK_AT - lens
    z /= np.linalg.norm(z)
    x = np.array([1.0, 0.0, 0.0])
    y = np.cross(z, x)
    return Pose(np.stack([x, y, z], axis=1), lens)


T_GRASP_WRIST_CAM = _mount((0.0, 0.07, -0.13))  # the 2F-85's
# The grippers that carry a wrist camera (envs.robots.gripper.GRIPPER_MODELS), and where (OpenCV
# camera pose in the grasp frame).
WRIST_MOUNTS: dict[str, Pose] = {"2f85": T_GRASP_WRIST_CAM, "franka_hand": _mount((0.0, 0.06, -0.09))}


def wrist_intrinsics(size: str = DEFAULT_WRIST_IMAGE) -> Intrinsics:
    """The wrist image's intrinsics of ``size`` (``WRIST_IMAGES``: ``"320x240"`` or ``"640x480"``)."""
    if size not in WRIST_IMAGES:
        raise EnvConfigError(f"the wrist image is one of {sorted(WRIST_IMAGES)}, found {size!r}")
    return WRIST_IMAGES[size]


def wrist_mount(gripper: str) -> Pose:
    """``T_grasp_cam`` of the wrist camera on gripper model ``gripper``, or an ``EnvConfigError``
    saying it has none."""
    if gripper not in WRIST_MOUNTS:
        raise EnvConfigError(f"gripper {gripper!r} has no wrist camera mount (the wrist camera is mounted on: "
                             f"{', '.join(sorted(WRIST_MOUNTS))})")
    return WRIST_MOUNTS[gripper]
