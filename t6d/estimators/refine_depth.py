"""Depth refinement as an estimator stage: ``DepthRefiner`` wraps another estimator and
registers each detected object's model to the depth points inside its box.

Per detection (poses ``T_cam_obj``, OpenCV camera frame, metres):

1. **Segmentation.** The valid depth pixels in the detection box (the box of the estimated
   pose's projected model when the estimator gives none) are back-projected with K. The
   support plane is fitted by RANSAC on the box grown by ``context`` (the table dominates the
   ring around an object); points within ``plane_tol`` of it or below it are removed, and the
   largest 3D connected component of the rest (links < ``cluster_link``) is the object cloud.
2. **Hypotheses.** With ``use_estimate_pose``: the estimate's rotation and its half turns
   about the model x, y and z axes (the usual flips of boxes and cans), each at the estimate's
   translation and at the cloud centroid pushed back along its ray by the object's mean half
   extent. Always (when a plane was found): every stable pose of the object
   (:func:`sim.stable_poses.stable_poses`) standing on the fitted plane, turned about the
   plane normal in ``yaw_steps`` steps, centred over the cloud centroid.
3. **Registration.** Batched point-to-plane ICP, scene -> camera-facing model surface
   (:mod:`t6d.icp`): a coarse pass on all hypotheses (``coarse_points`` points), then a fine
   pass on all object points for the ``fine_keep`` best distinct poses plus, in pose mode,
   the estimate's own two hypotheses.
4. **Scoring.** ``inlier fraction - free-space violations - plane penetration``: the share of
   cloud points within ``inlier_dist`` of the model, minus the share of camera-facing model
   points that would hide a surface the depth image sees behind them, minus the share of model
   points below the plane. Fits within ``tie_score`` of the best explain the depth equally
   (a box's half turns, a can's turns): pose mode takes the one nearest the estimate's
   rotation, box mode the lowest inlier RMS. The pose is kept when its inlier fraction
   reaches ``min_inlier_fraction``.
5. **Restarts.** A bad start -- no acceptable fit, a fit scoring less than ``restart_score``
   (a wrong face fitted, or a neighbour's points in the cloud that dragged ICP off), or (pose mode)
   one turned more than ``restart_rotation_deg`` from the estimate -- is registered again (steps
   3-4, ties to the lowest RMS) with ICP rejecting matches beyond ``restart_dist`` instead of
   ``coarse_dist`` (a neighbour touching the object joins its cloud; beyond 1.5 cm its points no
   longer pull), from the first pass's starts and more: the inner estimator's other detections of
   the object (a network's other queries) and every stable pose centred on the cloud above the
   plane rather than on it (in a pile an object rests on its neighbours). The restart's fit is kept
   when it scores ``restart_margin`` more than the first.

A detection that cannot be refined -- no box, fewer than ``min_points`` object points, a
non-finite estimate in pose mode, no acceptable fit -- is returned **unrefined** (the inner
estimator's detection, unchanged), never dropped: the refiner adds depth and never loses a
detection the wrapped estimator made. (In box mode such a detection therefore carries the
inner estimator's pose.)

Ground truth: the refiner reads only the image, the depth, K, the inner estimator's output
and the object models. ``set_ground_truth`` / ``set_reference_grasp`` / ``reset`` / ``close`` are forwarded to the
inner estimator and nothing is kept here; ``uses_ground_truth`` is the inner estimator's flag,
since it tells callers whether the pipeline's output depends on the hand-off (an oracle
inside still needs it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.pose import Pose
from t6d.detection import Detection, select_target_detection
from t6d.estimators.base import Estimator, check_inputs
from t6d.icp import ModelCloud, Plane, backproject, fit_plane_ransac, icp_point_to_plane, match_facing


@dataclass(frozen=True)
class RefineConfig:
    """Refiner settings (lengths [m]).

    max_points: object-cloud points kept for registration (random subset).
    coarse_points / coarse_iterations / coarse_dist: the pass over every hypothesis.
    fine_keep / fine_iterations / fine_dist: the pass over the best ``fine_keep``.
    yaw_steps: turns about the plane normal per stable pose.
    context: the box is grown by this fraction of its size on each side for the plane fit.
    plane_tol: RANSAC threshold and the height above the plane below which points are table.
    cluster_link: largest link inside one connected component of the object cloud.
    inlier_dist: a cloud point within this of the posed model is an inlier.
    free_space_tol: a model point in front of the seen depth by more than this is a violation.
    min_points: fewer object points than this: no refinement.
    min_inlier_fraction: a fit below this inlier fraction is rejected.
    max_stable_poses: most probable stable poses used.
    tie_score: fits scoring within this of the best are ties (broken toward the estimate).
    best_per_object: refine only the most confident detection of each object (one instance per
        object, as in YCB-Video and the benchmark; the others pass unchanged); False refines all.
    restarts: a bad start is registered again from other starts (module docstring, step 5).
    restart_score: a fit scoring less than this (step 4's score) is a bad start.
    restart_rotation_deg: so is a fit turned further than this from the estimate (pose mode).
    restart_margin: a restart's fit replaces the first only when it scores this much higher.
    restart_dist: a restart's ICP rejects matches farther than this (the first pass: ``coarse_dist``).
    """

    max_points: int = 1000
    best_per_object: bool = True
    coarse_points: int = 150
    coarse_iterations: int = 8
    coarse_dist: float = 0.03
    fine_keep: int = 4
    fine_iterations: int = 16
    fine_dist: float = 0.01
    yaw_steps: int = 12
    context: float = 0.5
    plane_tol: float = 0.006
    cluster_link: float = 0.012
    inlier_dist: float = 0.005
    free_space_tol: float = 0.01
    min_points: int = 30
    min_inlier_fraction: float = 0.3
    max_stable_poses: int = 6
    tie_score: float = 0.05
    restarts: bool = True
    restart_score: float = 0.85
    restart_rotation_deg: float = 90.0
    restart_margin: float = 0.02
    restart_dist: float = 0.015


def _turn(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def _frame_from_normal(n: np.ndarray) -> np.ndarray:
    """(3, 3) R_cam_plane whose z axis is the unit vector ``n``."""
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, n)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(n, x), n], axis=1)


def _homogeneous(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


class DepthRefiner(Estimator):
    """Refines another estimator's poses with the depth image (see the module docstring).

    Args:
        inner: the wrapped estimator (its boxes and classes are always used; its poses only
            when ``use_estimate_pose``).
        library: the ``sim.objects.ObjectLibrary`` of the objects (meshes, stable poses).
        use_estimate_pose: False is the box-only ablation: the estimate's rotation and
            translation are ignored, hypotheses come from the plane and the cloud alone.
        config: :class:`RefineConfig`.
        seed: seed of RANSAC and point subsampling (``reset(seed)`` reseeds it).
        collision: ``sim.collision.CollisionSettings`` for the stable poses' centre of mass
            (None: the library default, whose parts are cached on disk).
    """

    def __init__(self, inner: Estimator, library, use_estimate_pose: bool = True,
                 config: RefineConfig | None = None, seed: int | None = 0, collision=None) -> None:
        if not isinstance(inner, Estimator):
            raise TypeError(f"inner must be an Estimator, found {type(inner).__name__}")
        self.inner = inner
        self.library = library
        self.use_estimate_pose = bool(use_estimate_pose)
        self.config = config or RefineConfig()
        self.collision = collision
        self._seed = seed
        self.rng = np.random.default_rng(seed)
        self._models: dict[int, tuple] = {}

    # -- the Estimator interface, forwarded ---------------------------------------------
    @property
    def uses_ground_truth(self) -> bool:  # type: ignore[override]
        return bool(getattr(self.inner, "uses_ground_truth", False))

    @property
    def uses_visibility(self) -> bool:  # type: ignore[override]
        return bool(self.inner.uses_visibility)

    def error_source(self, obj_id: int):
        return self.inner.error_source(obj_id)  # the inner estimate's; refining does not change where it came from

    def set_ground_truth(self, ground_truth) -> None:
        self.inner.set_ground_truth(ground_truth)  # forwarded only; never read here

    def set_frame_id(self, scene_id: int, im_id: int) -> None:
        self.inner.set_frame_id(scene_id, im_id)

    def set_frame_context(self, context) -> None:
        self.inner.set_frame_context(context)

    def set_reference_grasp(self, obj_id: int, T_obj_grasp) -> None:
        self.inner.set_reference_grasp(obj_id, T_obj_grasp)  # forwarded only; never read here

    def reset(self, seed: int | None = None) -> None:
        self.inner.reset(seed)
        self.rng = np.random.default_rng(self._seed if seed is None else seed)

    def close(self) -> None:
        self.inner.close()

    def estimate(self, rgb, depth, K) -> list[Detection]:
        dets = self.inner.estimate(rgb, depth, K)
        if depth is None:
            return dets
        check_inputs(rgb, depth, K)
        depth = np.asarray(depth, dtype=np.float32)
        K = np.asarray(K, dtype=np.float64)
        if not self.config.best_per_object:
            return [self.refine(d, depth, K) for d in dets]
        # One instance per object (YCB-Video, the benchmark): refine each object's most
        # confident detection; its duplicates (DETR queries on the same object) pass unchanged.
        keep = {id(select_target_detection(dets, obj_id)) for obj_id in {d.obj_id for d in dets}}
        return [self.refine(d, depth, K, [o for o in dets if o.obj_id == d.obj_id and o is not d])
                if id(d) in keep else d for d in dets]

    # -- one detection ------------------------------------------------------------------
    def _model(self, obj_id: int):
        """(ModelCloud, stable poses T_plane_obj list, mean half extent [m], centre (3,))."""
        if obj_id not in self._models:
            from sim.stable_poses import stable_poses

            obj = self.library.by_id(obj_id)
            cloud = ModelCloud(obj.mesh, seed=obj_id)
            poses = [s.T_plane_obj for s in stable_poses(obj, settings=self.collision)]
            v = np.asarray(obj.mesh.vertices)
            half = float(np.ptp(v, axis=0).mean() / 2)
            self._models[obj_id] = (cloud, poses[: self.config.max_stable_poses], half, obj.bounding_sphere[0])
        return self._models[obj_id]

    def refine(self, det: Detection, depth: np.ndarray, K: np.ndarray, others=()) -> Detection:
        """The detection with its pose registered to ``depth``, or unchanged (see module).
        ``others``: the inner estimator's other detections of the object (a restart's starts)."""
        if det.obj_id not in self.library:
            return det
        finite = bool(np.all(np.isfinite(det.R)) and np.all(np.isfinite(det.t)))
        if self.use_estimate_pose and not finite:
            return det
        cloud, poses, half, centre = self._model(det.obj_id)
        box = self._box(det, depth.shape, K, cloud, finite)
        if box is None:
            return det
        scene, plane = self._segment(depth, K, box)
        if len(scene) < self.config.min_points:
            return det
        hyps = self._hypotheses(det, scene, plane, poses, half, centre)
        if not len(hyps):
            return det
        R_est = det.R if self.use_estimate_pose else None
        best = self._register(scene, plane, cloud, hyps, depth, K, R_est)
        if self.config.restarts and self._bad_start(best, R_est):
            starts = np.concatenate([hyps, self._restart_hypotheses(others, scene, plane, poses, half, centre)])
            again = self._register(scene, plane, cloud, starts, depth, K, reject=self.config.restart_dist)
            if again is not None and (best is None or again[1] > best[1] + self.config.restart_margin):
                best = again
        return det if best is None else Detection(det.obj_id, det.score, Pose.from_matrix(best[0]), det.box_xyxy)

    def _bad_start(self, fit, R_est) -> bool:
        """Whether a fit ``(T, score, inlier fraction)`` (or None: none acceptable) explains the
        depth poorly or ended turned far from the estimate ``R_est`` (None in box mode)."""
        cfg = self.config
        if fit is None or fit[1] < cfg.restart_score:
            return True
        if R_est is None:
            return False
        cos = (np.trace(fit[0][:3, :3].T @ R_est) - 1) / 2
        return bool(cos < np.cos(np.deg2rad(cfg.restart_rotation_deg)))

    def _box(self, det, shape, K, cloud, finite):
        """(x0, y0, x1, y1) [px]: the detection's box, else the estimate's projected model."""
        if det.box_xyxy is not None:
            box = np.asarray(det.box_xyxy, dtype=np.float64)
            return box if box.shape == (4,) and np.all(np.isfinite(box)) else None
        if not (self.use_estimate_pose and finite):
            return None
        p = det.T_cam_obj.transform_points(cloud.points)
        if np.any(p[:, 2] <= 1e-3):
            return None
        uv = p[:, :2] / p[:, 2:] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
        return np.array([*uv.min(axis=0), *(uv.max(axis=0) + 1)])

    def _segment(self, depth, K, box) -> tuple[np.ndarray, Plane | None]:
        """The object cloud (N, 3) [m] and the support plane (or None)."""
        cfg = self.config
        x0, y0, x1, y1 = box
        stride = max(1, int(np.sqrt(max((x1 - x0) * (y1 - y0), 1) / 4000)))  # ~4000 box pixels
        pts = backproject(depth, K, box, stride)
        gx, gy = cfg.context * (x1 - x0), cfg.context * (y1 - y0)
        around = backproject(depth, K, (x0 - gx, y0 - gy, x1 + gx, y1 + gy), 2 * stride)  # ~4x area, 1/4 the pixels
        plane, _ = fit_plane_ransac(around, self.rng, cfg.plane_tol, min_inliers=max(50, len(around) // 5))
        if plane is not None:
            pts = pts[plane.signed_distance(pts) > cfg.plane_tol]
        if len(pts) < cfg.min_points:
            return pts, plane
        pts = _largest_component(pts, cfg.cluster_link)
        if len(pts) > cfg.max_points:
            pts = pts[self.rng.choice(len(pts), cfg.max_points, replace=False)]
        return pts, plane

    def _hypotheses(self, det, scene, plane, poses, half, centre) -> np.ndarray:
        """(H, 4, 4) initial T_cam_obj."""
        c = scene.mean(axis=0)
        hyps = []
        if self.use_estimate_pose:
            hyps += _pose_starts(det, c, half, centre)
        if plane is not None:
            # The cloud centroid pushed back along its ray, dropped onto the plane: the foot
            # of the object's centre of mass (a stable pose puts the COM over its origin).
            back = _pushed_back(c, half)
            foot = back - plane.signed_distance(back[None])[0] * plane.normal
            for R_cam_rest, T_plane_obj in self._rests(plane, poses):
                hyps.append(_homogeneous(R_cam_rest @ T_plane_obj.R, foot + R_cam_rest @ T_plane_obj.t))
        return np.array(hyps).reshape(-1, 4, 4)

    def _rests(self, plane, poses):
        """(R_cam_rest, T_plane_obj) of every stable pose turned about the plane's normal in
        ``yaw_steps`` steps (R_cam_rest: the plane's frame turned, z along its normal)."""
        R_cam_plane = _frame_from_normal(plane.normal)
        for T_plane_obj in poses:
            for yaw in np.arange(self.config.yaw_steps) * 2 * np.pi / self.config.yaw_steps:
                yield R_cam_plane @ _turn(2, yaw), T_plane_obj

    def _restart_hypotheses(self, others, scene, plane, poses, half, centre) -> np.ndarray:
        """(H, 4, 4) a restart's starts beyond the first pass's: the inner estimator's other
        detections of the object (pose mode; each with its half turns, at its translation and at the
        cloud), and every stable pose turned about the support plane's normal with the object
        centred on the cloud, off the plane (in a pile an object may rest on a neighbour, where the
        first pass's starts stand it on the table)."""
        c = scene.mean(axis=0)
        back = _pushed_back(c, half)
        hyps = []
        if self.use_estimate_pose:
            for o in others:
                if np.all(np.isfinite(o.R)) and np.all(np.isfinite(o.t)):
                    hyps += _pose_starts(o, c, half, centre)
        if plane is not None:
            for R_cam_rest, T_plane_obj in self._rests(plane, poses):
                R = R_cam_rest @ T_plane_obj.R
                hyps.append(_homogeneous(R, back - R @ centre))
        return np.array(hyps).reshape(-1, 4, 4)

    def _register(self, scene, plane, cloud, hyps, depth, K, R_est=None, reject: float | None = None):
        """The best fit ``(T_cam_obj (4, 4), score, inlier fraction)`` from starts ``hyps``, or None
        when none reaches ``min_inlier_fraction`` (steps 3-4 of the module docstring). ``reject``
        [m]: the coarse passes' match rejection (default ``coarse_dist``)."""
        cfg = self.config
        reject = cfg.coarse_dist if reject is None else reject
        coarse = scene[self.rng.choice(len(scene), min(cfg.coarse_points, len(scene)), replace=False)]
        hyps = icp_point_to_plane(coarse, cloud, hyps, reject, cfg.coarse_iterations)
        score, _, _ = self._score(coarse, plane, cloud, hyps, depth, K)
        keep = _distinct(hyps, np.argsort(-score), cfg.fine_keep)
        if R_est is not None:  # the estimate's own two hypotheses always get the fine pass
            keep += [0, 1]
        top = hyps[keep]
        top = icp_point_to_plane(scene, cloud, top, reject, cfg.fine_iterations // 2)
        top = icp_point_to_plane(scene, cloud, top, cfg.fine_dist, cfg.fine_iterations - cfg.fine_iterations // 2)
        score, inlier_frac, rms = self._score(scene, plane, cloud, top, depth, K)
        # Fits within ``tie_score`` of the best explain the depth equally (a box turned by a
        # half turn, a can by any turn): take the one nearest the estimate's rotation, or
        # the lowest RMS in box mode.
        near = np.flatnonzero(score >= score.max() - cfg.tie_score)
        if R_est is not None:
            cos = (np.einsum("hij,ij->h", top[near, :3, :3], R_est) - 1) / 2
            best = int(near[np.argmax(cos)])
        else:
            best = int(near[np.argmin(rms[near])])
        ok = inlier_frac[best] >= cfg.min_inlier_fraction and np.all(np.isfinite(top[best]))
        return (top[best], float(score[best]), float(inlier_frac[best])) if ok else None

    def _score(self, scene, plane, cloud, hyps, depth, K):
        """(H,) score, (H,) inlier fraction, (H,) inlier RMS [m] of hypotheses (H, 4, 4)."""
        cfg = self.config
        T_obj_cam = np.linalg.inv(hyps)
        p = np.einsum("hij,nj->hni", T_obj_cam[:, :3, :3], scene) + T_obj_cam[:, None, :3, 3]  # [H, N, 3]
        # Point-to-plane distance to the camera-facing match within fine_dist (the point
        # distance to the samples, ~5 mm apart on a large box, would blur the count).
        q, nrm, w = match_facing(p, T_obj_cam, cloud, cfg.fine_dist)
        d = np.where(w > 0, np.abs(((p - q) * nrm).sum(axis=2)), np.inf)  # [H, N]
        inl = d < cfg.inlier_dist
        frac = inl.mean(axis=1)
        rms = np.sqrt((np.where(inl, d, 0) ** 2).sum(axis=1) / np.maximum(inl.sum(axis=1), 1))
        # Free space: camera-facing model points must not lie in front of the seen surface.
        sub = slice(None, None, max(1, len(cloud.points) // 600))
        m = np.einsum("hij,nj->hni", hyps[:, :3, :3], cloud.points[sub]) + hyps[:, None, :3, 3]  # [H, M, 3]
        n = np.einsum("hij,nj->hni", hyps[:, :3, :3], cloud.normals[sub])
        facing = ((n * m).sum(axis=2) < 0) & (m[:, :, 2] > 1e-3)
        z = np.maximum(m[:, :, 2], 1e-3)
        u = np.round(m[:, :, 0] / z * K[0, 0] + K[0, 2]).astype(int)
        v = np.round(m[:, :, 1] / z * K[1, 1] + K[1, 2]).astype(int)
        inside = facing & (u >= 0) & (u < depth.shape[1]) & (v >= 0) & (v < depth.shape[0])
        seen = np.where(inside, depth[np.clip(v, 0, depth.shape[0] - 1), np.clip(u, 0, depth.shape[1] - 1)], np.nan)
        valid = inside & np.isfinite(seen) & (seen > 0)
        violation = (valid & (z < seen - cfg.free_space_tol)).sum(axis=1) / np.maximum(facing.sum(axis=1), 1)
        below = np.zeros(len(hyps))
        if plane is not None:
            all_m = m.reshape(-1, 3)
            below = (plane.signed_distance(all_m).reshape(len(hyps), -1) < -cfg.free_space_tol).mean(axis=1)
        score = np.where(np.isfinite(frac), frac - violation - below, -np.inf)
        return score, frac, rms


def _pushed_back(cloud_centroid: np.ndarray, half: float) -> np.ndarray:
    """The cloud centroid (camera frame) pushed back along its ray by ``half`` [m]: the camera sees
    an object's front, so its centre lies about half its extent behind the seen points' centroid."""
    return cloud_centroid + half * cloud_centroid / np.linalg.norm(cloud_centroid)


def _pose_starts(det: Detection, cloud_centroid: np.ndarray, half: float, centre: np.ndarray) -> list[np.ndarray]:
    """A pose estimate's starts: its rotation and its half turns about the model axes (the usual
    flips of boxes and cans), each at its translation and with the model ``centre`` at the cloud
    centroid pushed back along its ray by ``half`` (the object's mean half extent) [m]."""
    back = _pushed_back(cloud_centroid, half)
    out = []
    for R in [det.R] + [det.R @ _turn(a, np.pi) for a in range(3)]:
        out.append(_homogeneous(R, det.t))
        out.append(_homogeneous(R, back - R @ centre))
    return out


def _distinct(hyps: np.ndarray, order: np.ndarray, count: int, cos_tol: float = 0.996,
              dist_tol: float = 0.005) -> list[int]:
    """Up to ``count`` indices from ``order`` whose poses differ pairwise by > ~5 deg or > 5 mm
    (many hypotheses converge to one pose; refining copies wastes the fine pass)."""
    keep: list[int] = []
    for i in order:
        if all((np.trace(hyps[i, :3, :3].T @ hyps[j, :3, :3]) - 1) / 2 < cos_tol
               or np.linalg.norm(hyps[i, :3, 3] - hyps[j, :3, 3]) > dist_tol for j in keep):
            keep.append(int(i))
            if len(keep) == count:
                break
    return keep


def _largest_component(points: np.ndarray, link: float) -> np.ndarray:
    """The points of the largest connected component (edges between points closer than ``link``)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(points).query_pairs(link, output_type="ndarray")  # [E, 2]
    n = len(points)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return points[labels == np.bincount(labels).argmax()]
