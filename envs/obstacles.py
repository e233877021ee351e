"""The collision scene a grasp is planned in, among the target's neighbours: obstacle points in
the world frame [m], and the one test of the 2F-85's swept volume against them.

The geometry is points, and the test one matrix product per chunk of grasps. Measured against
surface samplings, a kd-tree, Open3D's ray casting and python-fcl's exact mesh test on two sets of
10 piles (``perf/collision_test.py``), each model's surface covered by points 4 mm apart agrees
with a dense 1 mm reference on 99.2-99.7 % of grasps at 2.7-3.4x the CPU of the former 1,500 model
points (98.2-99.4 %): the cheapest at >= 99 %. A clutter episode's planning step (``carved``) takes
a median 83-190 ms CPU with it (52-143 ms before). Points 3 mm apart agree on 99.5-99.8 % at 5-6x,
Open3D's 4 mm rays on 99.7-99.9 % at 3.8-5x (a 300 MB extra), python-fcl on 99.7-99.9 % at 6-9x.

Where the points come from (``ObstacleConfig.source``):

- ``truth``: every other object's surface points (``ObstacleConfig.model_spacing`` apart) at its
  true pose (the oracle's scene: the truth, hidden parts included).
- ``depth``: the depth image back-projected to the world, minus the table (points less than
  ``table_band`` above its known plane) and minus the target's own points (within
  ``explain_radius`` of its model points at its estimated pose). Sees what is visible, known
  objects or not; blind behind them; a target pose off by more than the radius leaves part of
  the target standing in its own way.
- ``poses``: the surface points of every *other* object the estimator detected, at its
  estimated pose (SceneReplica builds its collision scene this way). Sees hidden parts of
  detected objects; blind to anything undetected.
- ``depth+poses``: both.
- ``carved``: the depth points as ``depth``, and the detected objects' model points only where the
  image does not show free space there: a model point that projects to a pixel whose observed depth
  lies more than ``carve_margin`` beyond it is in front of what the camera saw, in space the camera
  saw through, so it is dropped (free-space carving); a point behind the observed surface, or where
  the image has no reading or does not reach, is kept. Unseen space behind objects is thus what the
  estimated models say is there: occupied where a detected object's model reaches into it, free
  elsewhere. A neighbour estimated 4 cm in front of where it is blocks nothing; one estimated
  behind its visible surface still fills the space it hides.

Every source but ``truth`` keeps one detection per object, its best (:func:`distinct_detections`): a
direct-regression network answers with several queries for one object, and the target's own
duplicates, put as obstacles around it, refused every grasp; a neighbour's second answer 6 cm off
blocked a target estimated within 0.2 mm.

The default is ``carved`` (issue 52), by measurement: on 40 piles of the shipped checkpoint's five
objects (seeds 9100-9139) ``t6d+depth`` lifted 85 % of the targets it detected where the oracle
lifted 91 % of the same piles, no failure with a target pose within 5 mm / 5 deg was the scene
model's, and no collision hit a neighbour first; planning among the estimated poses alone lifted
29 % before one detection per object was kept (``poses`` was the default then), and planning costs
1.3-1.7x ``poses``'s (``perf/collision_test.py``: a median 83-190 ms CPU per episode against 49-153 ms).

Nothing here reads a scene: an estimated episode's collision scene is a function of the
image, the intrinsics, the camera pose and the detections only
(:func:`observed_obstacles`; ``tests/test_clutter.py`` checks that moving a neighbour after
the image leaves it unchanged).

The gripper (:func:`gripper_collides`) is the boxes of its ``envs.robots.geometry.HandGeometry``
(open fingers, links, palm), each from the back of the gripper (``HandGeometry.back_z``) to its
front, swept along the approach axis from ``approach_start`` behind the grasp; plus, at the
grasp itself, the slot between the fingers up to the closed fingertips -- a neighbour there is
squeezed with the target. Grasp frame: x = closing axis, z = approach axis, origin between the
pads (``envs.grasp_sets``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from envs.errors import EnvConfigError
from envs.robots.geometry import ROBOTIQ_2F85, HandGeometry
from sim.pose import Pose
from sim.object_model import voxel_thin
from t6d.detection import Detection, select_target_detection
from t6d.icp import backproject

OBSTACLE_SOURCES = ("truth", "depth", "poses", "depth+poses", "carved")


@dataclass(frozen=True)
class ObstacleConfig:
    """How an estimated episode's collision scene is made and tested (lengths [m]).

    source: see the module docstring (``truth`` is the oracle's; the world picks it for the
        oracle whatever this says).
    margin: clearance every gripper box keeps from every obstacle point.
    explain_radius: a depth point this close to the target's model points at its estimated
        pose is the target's (not an obstacle).
    table_band: depth points less than this above the table top are the table.
    stride: every ``stride``-th depth pixel in u and v.
    voxel: depth points are thinned to one per cube of this edge.
    model_spacing: models enter as their surface covered by points this far apart
        (``ObjectModel.surface_points``; no surface point more than ~5 mm from one, inside the
        margin's reach), the cheapest geometry measured to agree with a dense reference on >= 99 %
        of grasps (module docstring).
    crop: obstacle points farther than this from the target's estimated centre cannot touch a
        gripper grasping it (the swept gripper reaches at most ~0.43 m from its pinch point).
    carve_margin: ``carved``: a model point is in seen free space when the observed depth at its
        pixel lies more than this beyond it -- past the sensor's noise (a few mm at 1 m) and a
        surface's sampling, short of a neighbour's thickness.
    """

    source: Literal["depth", "poses", "depth+poses", "carved"] = "carved"
    margin: float = 0.004
    explain_radius: float = 0.02
    table_band: float = 0.006
    stride: int = 2
    voxel: float = 0.004
    model_spacing: float = 0.004
    crop: float = 0.6
    carve_margin: float = 0.015

    @property
    def reads_depth(self) -> bool:
        """Whether the scene is made from the depth image (so an episode renders it)."""
        return self.source in ("depth", "depth+poses", "carved")

    def __post_init__(self) -> None:
        if self.source not in OBSTACLE_SOURCES[1:]:
            raise EnvConfigError(f"obstacle source must be one of {OBSTACLE_SOURCES[1:]}, found {self.source!r}")


def distinct_detections(detections: list[Detection]) -> list[Detection]:
    """The best-scoring detection of each object (``t6d.detection.select_target_detection``, the one
    ranking rule), objects in the order they first appear: a benchmark pile (like a YCB-Video frame)
    holds each object at most once (``envs.pile_scenes`` draws its objects without replacement), so a
    second detection of an object is a duplicate query of the network, wherever it lies."""
    return [select_target_detection(detections, obj_id) for obj_id in dict.fromkeys(int(d.obj_id) for d in detections)]


def carve(points: np.ndarray, depth: np.ndarray, K: np.ndarray, T_world_cam: Pose, margin: float) -> np.ndarray:
    """The world points [m] that the image does not show to be free: a point is dropped when it
    projects into the image in front of the camera onto a pixel with a reading more than ``margin``
    [m] beyond the point's own depth (the camera saw through where it would be)."""
    if len(points) == 0:
        return points
    cam = T_world_cam.inverse().transform_points(points)
    z = cam[:, 2]
    h, w = depth.shape
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.floor(K[0, 0] * cam[:, 0] / z + K[0, 2]).astype(np.int64, copy=False)
        v = np.floor(K[1, 1] * cam[:, 1] / z + K[1, 2]).astype(np.int64, copy=False)
    inside = (z > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    seen = np.zeros(len(points))
    seen[inside] = depth[v[inside], u[inside]]
    free = inside & np.isfinite(seen) & (seen > 0) & (seen > z + margin)
    return points[~free]


def model_points_at(detections_or_poses, library, spacing: float | None = None) -> np.ndarray:
    """(N, 3) points of objects ``(obj_id, T_world_obj)`` in the world [m]: their 1,500 model points,
    or with ``spacing`` their surface that far apart (``ObjectModel.surface_points``)."""
    return _posed([(library.by_id(obj_id), T) for obj_id, T in detections_or_poses], spacing)


def _posed(objects_and_poses, spacing: float | None) -> np.ndarray:
    parts = [T.transform_points(obj.points if spacing is None else obj.surface_points(spacing))
             for obj, T in objects_and_poses]
    return np.concatenate(parts) if parts else np.zeros((0, 3))


def truth_obstacles(objects_and_poses, config: ObstacleConfig = ObstacleConfig()) -> np.ndarray:
    """The oracle's collision scene: ``(ObjectModel, T_world_obj)`` of every object but the
    target at its true pose -> their surfaces in the world [m], ``config.model_spacing`` apart."""
    return _posed(objects_and_poses, config.model_spacing)


def observed_obstacles(depth: np.ndarray | None, K: np.ndarray, T_world_cam: Pose, detections: list[Detection],
                       target: Detection | None, library, table_top_z: float,
                       config: ObstacleConfig = ObstacleConfig()) -> np.ndarray:
    """An estimated episode's collision scene from what the robot has: (N, 3) world points [m].

    Args:
        depth: (H, W) depth image [m] (0 = no reading), as the estimator saw it (None: no depth).
        K: (3, 3) intrinsics [px]; T_world_cam: the camera's pose (OpenCV axes).
        detections: everything the estimator returned (poses ``T_cam_obj``).
        target: the detection the grasp is planned from (``t6d.detection.target_estimate``);
            it is never an obstacle.
        library: the object library (model points of detected objects).
        table_top_z: the table plane's height [m] (known to the robot, as its own base is).
    """
    distinct = distinct_detections(([target] if target is not None else []) + list(detections))
    others = [d for d in distinct if d is not target]
    known = [(d.obj_id, T_world_cam @ d.T_cam_obj) for d in ([target] if target is not None else []) + others]
    parts = []
    if config.reads_depth and depth is not None:
        cam = backproject(depth, K, (0, 0, depth.shape[1], depth.shape[0]), stride=config.stride)
        pts = T_world_cam.transform_points(cam) if len(cam) else cam
        pts = pts[pts[:, 2] > table_top_z + config.table_band]
        if target is not None and len(pts):
            centre = known[0][1].t
            pts = pts[np.linalg.norm(pts - centre, axis=1) < config.crop]
        pts = voxel_thin(pts, config.voxel)
        if target is not None and len(pts):
            from scipy.spatial import cKDTree

            dist, _ = cKDTree(model_points_at(known[:1], library)).query(pts, distance_upper_bound=config.explain_radius)
            pts = pts[~np.isfinite(dist)]
        parts.append(pts)
    if config.source in ("poses", "depth+poses", "carved"):
        models = model_points_at(known[1:] if target is not None else known, library, config.model_spacing)
        if config.source == "carved" and depth is not None:
            models = carve(models, depth, K, T_world_cam, config.carve_margin)
        parts.append(models)
    parts = [p for p in parts if len(p)]
    return np.concatenate(parts) if parts else np.zeros((0, 3))


def gripper_collides(points: np.ndarray, R: np.ndarray, t: np.ndarray, width: np.ndarray,
                     approach_start: float, margin: float = 0.004, chunk: int = 64,
                     hand: HandGeometry = ROBOTIQ_2F85) -> np.ndarray:
    """(N,) bool: whether grasp ``i`` of ``hand`` (``R[i]``, ``t[i]``: ``T_world_grasp`` [m]; jaws
    closing to ``width[i]`` [m]) puts the gripper into an obstacle point, at the grasp or on its
    straight approach from ``approach_start`` [m] behind it (module docstring)."""
    n = len(t)
    out = np.zeros(n, dtype=bool)
    if n == 0 or len(points) == 0:
        return out
    # (|x| range, |y| max, z range) in the grasp frame, grown by the margin
    swept = [((x0 - margin if x0 > 0 else -1.0, x1 + margin), y + margin,
              (hand.back_z - approach_start - margin, z1 + margin)) for (x0, x1), y, (_, z1) in hand.boxes]
    y_max = max(y for _, y, _ in swept)
    x_max = max(x1 for (_, x1), _, _ in swept)
    pts = np.asarray(points, dtype=np.float32)
    for s in range(0, n, chunk):
        Rc = np.asarray(R[s:s + chunk], dtype=np.float32)
        tc = np.asarray(t[s:s + chunk], dtype=np.float32)
        c = len(Rc)
        # the points in each grasp frame, R^T (p - t) = p R - t R, as one matrix product  [P, c, 3]
        local = (pts @ Rc.transpose(1, 0, 2).reshape(3, 3 * c)).reshape(len(pts), c, 3)
        local -= np.einsum("cj,cji->ci", tc, Rc)[None]
        ax, ay, z = np.abs(local[..., 0]), np.abs(local[..., 1]), local[..., 2]
        near = (ay <= y_max) & (ax <= x_max)  # prunes most pairs before the box tests
        front = (hand.tip_z(np.asarray(width[s:s + chunk])) + margin).astype(np.float32)[None]
        hit = np.zeros(ax.shape, dtype=bool)
        for (x0, x1), y, (z0, z1) in swept:
            hit |= near & (ax >= x0) & (ax <= x1) & (ay <= y) & (z >= z0) & (z <= z1)
        # the slot between the fingers at the grasp, up to the fingertips once closed
        hit |= near & (ax <= hand.finger_outer_x + margin) & (ay <= hand.finger_half_y + margin) & (z >= hand.back_z) \
            & (z <= front)
        out[s:s + c] = hit.any(axis=0)
    return out


__all__ = ["OBSTACLE_SOURCES", "ObstacleConfig", "carve", "distinct_detections", "gripper_collides",
           "observed_obstacles", "truth_obstacles"]
