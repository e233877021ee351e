"""Camera intrinsics, viewpoint sampling, and the one MuJoCo <-> OpenCV camera-frame conversion.

Camera frame convention of the whole project: **OpenCV** -- x right, y down, z forward (the
optical axis). MuJoCo cameras look along their -z axis with y up; the two frames differ by a
rotation of pi about x, ``R_mjcam_cvcam = diag(1, -1, -1)``, applied only in
:func:`mujoco_camera_pose`. A pixel (u, v) has its centre at integer coordinates (OpenCV/BOP).
Quaternions are MuJoCo's (w, x, y, z).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from sim.pose import Pose

# Rotation between MuJoCo's camera frame (x right, y up, z backward) and OpenCV's
# (x right, y down, z forward); it is its own inverse.
_R_MJCAM_CVCAM = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels (OpenCV convention: pixel centres at integers).

    width, height: image size [px]; fx, fy: focal lengths [px]; cx, cy: principal point [px].
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_K(cls, K: np.ndarray, width: int, height: int) -> Intrinsics:
        K = np.asarray(K, dtype=np.float64).reshape(3, 3)
        return cls(int(width), int(height), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """(N, 3) points in the OpenCV camera frame [m] -> (N, 2) pixel coordinates (u, v)."""
        p = np.asarray(points_cam, dtype=np.float64)
        return np.stack([self.fx * p[:, 0] / p[:, 2] + self.cx, self.fy * p[:, 1] / p[:, 2] + self.cy], axis=1)


# YCB-Video's camera (the Asus Xtion of the real dataset): 640x480.
YCBV_INTRINSICS = Intrinsics(640, 480, fx=1066.778, fy=1067.487, cx=312.9869, cy=241.3109)


def configure_mujoco_camera(camera, intr: Intrinsics) -> None:
    """Give an ``MjsCamera`` (``spec.worldbody.add_camera()``) the pinhole intrinsics ``intr``.

    MuJoCo takes the focal length and principal point in pixels once a sensor size is set
    (the sensor size only fixes the pixel pitch; 10 um here, any value gives the same image).
    MuJoCo's principal-point offset is measured from the image centre in OpenGL window
    coordinates (pixel i spans [i, i+1]), with the opposite sign to OpenCV's: checked by
    rendering spheres at known points (``tests/test_sim_render.py``), within 0.1 px.

    :func:`shifted_mujoco_camera` moves the principal point of the compiled camera for a while.
    """
    pitch = 1e-5  # [m/px], arbitrary
    camera.resolution = [intr.width, intr.height]
    camera.sensor_size = [intr.width * pitch, intr.height * pitch]
    camera.focal_pixel = [intr.fx, intr.fy]
    # OpenCV centre (cx, cy) is OpenGL window coordinate (cx + 0.5, cy + 0.5).
    camera.principal_pixel = [intr.width / 2 - (intr.cx + 0.5), intr.height / 2 - (intr.cy + 0.5)]


@contextmanager
def shifted_mujoco_camera(model, cam_id: int, du: float, dv: float) -> Iterator[None]:
    """Within the ``with`` block, camera ``cam_id`` of a compiled ``MjModel`` renders the image
    of its intrinsics with the principal point moved to (cx + du, cy + dv) [px]: scene point
    seen at pixel (u, v) is then drawn at (u + du, v + dv). Renderers pick it up at their
    next ``update_scene``; the camera's own values are restored exactly on exit.

    ``model.cam_intrinsic`` holds (fx, fy, offset_x, offset_y) in sensor length [m]; the
    offset is :func:`configure_mujoco_camera`'s ``width / 2 - (cx + 0.5)`` times the pixel
    pitch ``cam_sensorsize / cam_resolution``, so moving cx by du moves it by -du pitches.
    """
    pitch = model.cam_sensorsize[cam_id] / model.cam_resolution[cam_id]  # (2,) [m/px]
    saved = model.cam_intrinsic[cam_id].copy()
    model.cam_intrinsic[cam_id, 2:] = saved[2:] - np.array([du, dv]) * pitch
    try:
        yield
    finally:
        model.cam_intrinsic[cam_id] = saved


def mujoco_camera_pose(T_world_cam: Pose) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV camera pose in the world -> MuJoCo camera ``(pos (3,) [m], quat (4,) wxyz)``."""
    R_world_mjcam = T_world_cam.R @ _R_MJCAM_CVCAM
    return T_world_cam.t.copy(), mat_to_quat_wxyz(R_world_mjcam)


def opencv_camera_pose(cam_xpos: np.ndarray, cam_xmat: np.ndarray) -> Pose:
    """MuJoCo camera pose (``data.cam_xpos``, ``data.cam_xmat``) -> OpenCV ``T_world_cam`` (copies,
    not views of the live state: a frame keeps the pose it was drawn from)."""
    R_world_mjcam = np.asarray(cam_xmat, dtype=np.float64).reshape(3, 3)
    return Pose(R_world_mjcam @ _R_MJCAM_CVCAM, np.array(cam_xpos, dtype=np.float64))


def mat_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix -> unit quaternion (w, x, y, z), w >= 0."""
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return q if q[0] >= 0 else -q


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> Pose:
    """OpenCV ``T_world_cam`` of a camera at ``eye`` [m] whose optical axis passes ``target`` [m];
    image "up" (-y) is as close to world ``up`` as possible."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking straight along up: pick any right vector
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return Pose(np.stack([x, y, z], axis=1), eye)


@dataclass(frozen=True)
class ViewpointConfig:
    """Ranges a camera viewpoint is sampled from (uniformly).

    distance: camera-to-target distance [m]; elevation: above the table plane [rad];
    azimuth: about world z [rad]; target_jitter: per-axis offset of the look-at point [m];
    roll: rotation about the optical axis [rad].
    """

    distance: tuple[float, float] = (0.75, 1.1)
    elevation: tuple[float, float] = (np.deg2rad(30.0), np.deg2rad(75.0))
    azimuth: tuple[float, float] = (0.0, 2 * np.pi)
    target_jitter: float = 0.03
    roll: tuple[float, float] = (np.deg2rad(-10.0), np.deg2rad(10.0))


def sample_viewpoint(rng: np.random.Generator, target: np.ndarray,
                     config: ViewpointConfig = ViewpointConfig()) -> Pose:
    """A random OpenCV ``T_world_cam`` looking at ``target`` [m] (world frame, z up)."""
    d = rng.uniform(*config.distance)
    el = rng.uniform(*config.elevation)
    az = rng.uniform(*config.azimuth)
    look = np.asarray(target, dtype=np.float64) + rng.uniform(-1, 1, 3) * config.target_jitter
    eye = look + d * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    T_world_cam = look_at(eye, look)
    roll = rng.uniform(*config.roll)
    c, s = np.cos(roll), np.sin(roll)
    return T_world_cam @ Pose(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3))
