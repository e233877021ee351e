"""The tray of ``--task insert``: four low walls on the table around the place goal, whose inner
footprint is the object's own footprint in its resting pose plus ``clearance`` on each side.

The tray is a mocap body (``TRAY_BODY``) compiled with the scene, parked away from the table, and
moved to the goal once the goal is drawn (the goal needs the settled scene): a mocap body is fixed
in the world for the physics, as a tray standing on a table is. Its walls are as high as the
fingers allow: ``finger_margin`` below the fingertips of the goal's grasp (the one planned from the
true pose, at the goal), at most ``max_wall_height`` -- the issue's "at most the object's height
minus the finger depth". Frames: the tray frame is the goal's resting plane turned by the goal's
yaw, origin on the table top at the footprint's centre; x, y along the footprint's sides. Metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.robots.geometry import ROBOTIQ_2F85, HandGeometry
from sim.pose import Pose

TRAY_BODY = "place_tray"
_PARK = np.array([4.0, 0.0, 1.5])  # [m] far off the table, in the air: out of every contact


@dataclass(frozen=True)
class TrayConfig:
    """``clearance`` [m] per side; the walls' ``wall_thickness``, height range and ``finger_margin``
    [m]; ``inside_tol`` [m]: how far past the inner side a model point may be and still count inside
    (the walls' own contact margin)."""

    clearance: float = 0.010
    wall_thickness: float = 0.008
    max_wall_height: float = 0.03
    min_wall_height: float = 0.005
    finger_margin: float = 0.005
    inside_tol: float = 0.001


@dataclass(frozen=True)
class Tray:
    """A tray placed on the table: ``T_world_tray``, the inner half sides ``half_inner`` (x, y) [m]
    and the walls' ``height`` [m]."""

    T_world_tray: Pose
    half_inner: np.ndarray
    height: float

    def inside(self, points_world: np.ndarray, tol: float) -> bool:
        """Whether every point (N, 3) [m] is within the inner sides (``tol`` [m] past them allowed)."""
        local = (points_world - self.T_world_tray.t) @ self.T_world_tray.R
        return bool(np.all(np.abs(local[:, :2]) <= self.half_inner + tol))


def footprint(points: np.ndarray, T_plane_obj: Pose) -> tuple[np.ndarray, np.ndarray]:
    """The object's footprint in its resting plane's frame: (centre (x, y), half sides (x, y)) [m]
    of the model ``points`` at ``T_plane_obj``."""
    p = points @ T_plane_obj.R.T + T_plane_obj.t
    lo, hi = p[:, :2].min(0), p[:, :2].max(0)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def add_tray(spec, half_inner: np.ndarray, config: TrayConfig) -> None:
    """Add the tray's mocap body with its four walls (at their highest) to an uncompiled ``MjSpec``."""
    import mujoco

    body = spec.worldbody.add_body(name=TRAY_BODY, mocap=True, pos=list(_PARK))
    t, h = config.wall_thickness, config.max_wall_height
    hx, hy = float(half_inner[0]), float(half_inner[1])
    walls = (((hx + t / 2, 0.0), (t / 2, hy + t)), ((-hx - t / 2, 0.0), (t / 2, hy + t)),
             ((0.0, hy + t / 2), (hx + t, t / 2)), ((0.0, -hy - t / 2), (hx + t, t / 2)))
    for i, ((x, y), (sx, sy)) in enumerate(walls):
        body.add_geom(name=f"tray_wall{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[sx, sy, h / 2], pos=[x, y, h / 2],
                      rgba=[0.35, 0.45, 0.6, 1.0], friction=[0.8, 0.005, 0.0001])


def wall_height(T_world_grasp_goal: Pose, width: float, table_top_z: float, config: TrayConfig,
                hand: HandGeometry = ROBOTIQ_2F85) -> float:
    """[m] ``finger_margin`` below the lowest fingertip of ``hand``'s grasp ``T_world_grasp_goal`` (jaws
    ``width`` [m] apart, closed on the object), within the config's range."""
    tips = np.array([[sx * 0.5 * width, sy * hand.pad_half_y, float(hand.tip_z(width))]
                     for sx in (-1, 1) for sy in (-1, 1)])
    lowest = float((tips @ T_world_grasp_goal.R.T + T_world_grasp_goal.t)[:, 2].min()) - table_top_z
    return float(np.clip(lowest - config.finger_margin, config.min_wall_height, config.max_wall_height))


def place_tray(model, data, T_goal: Pose, T_plane_obj: Pose, points: np.ndarray, half_inner: np.ndarray,
               height: float, table_top_z: float) -> Tray:
    """Move the tray (compiled by :func:`add_tray`) around the object's goal pose ``T_goal``, its walls
    ``height`` [m] high; the tray's frame is the goal's resting plane turned by the goal's yaw, at the
    footprint's centre."""
    import mujoco

    R_plane = (T_goal @ T_plane_obj.inverse()).R
    psi = float(np.arctan2(R_plane[1, 0], R_plane[0, 0]))  # the plane's yaw (its tilt is the settling's)
    R = np.array([[np.cos(psi), -np.sin(psi), 0.0], [np.sin(psi), np.cos(psi), 0.0], [0.0, 0.0, 1.0]])
    p = (points @ T_goal.R.T + T_goal.t) @ R  # the goal's points in a frame turned by the yaw
    centre = R @ np.append(0.5 * (p[:, :2].min(0) + p[:, :2].max(0)), 0.0)
    T_world_tray = Pose(R, np.array([centre[0], centre[1], table_top_z]))
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, TRAY_BODY)
    data.mocap_pos[model.body_mocapid[b]] = T_world_tray.t
    data.mocap_quat[model.body_mocapid[b]] = [np.cos(psi / 2), 0.0, 0.0, np.sin(psi / 2)]
    for g in range(4):
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"tray_wall{g}")
        model.geom_size[gid][2] = height / 2  # lower than compiled: the bounding sphere still holds it
        model.geom_pos[gid][2] = height / 2
    mujoco.mj_forward(model, data)
    return Tray(T_world_tray, np.asarray(half_inner, dtype=np.float64), float(height))


def tray_body(model) -> int | None:
    """The tray's body id in ``model``, or None when the scene has no tray."""
    import mujoco

    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, TRAY_BODY)
    return None if b < 0 else int(b)
