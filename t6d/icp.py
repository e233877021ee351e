"""Registration pieces of the depth refiner: depth back-projection, a RANSAC plane, and a
batched point-to-plane ICP from the scene cloud to an object model (scipy ``cKDTree``).

Frames: scene points are in the OpenCV camera frame (x right, y down, z forward) [m]; model
points and normals are in the object's model frame [m]. A hypothesis is ``T_cam_obj`` as a
(4, 4) matrix; ICP works on its inverse, the scene points mapped into the model frame.

The ICP is point-to-plane (Chen & Medioni, IVC 1992) solved by Gauss-Newton on the linearised
error (Low, UNC TR04-004, 2004), run for H hypotheses at once: one k-d tree query serves all of
them. Correspondences go scene -> model (each scene point to its nearest model point), so a
partial view registers without knowing which part of the model is seen; a model point only
counts when its normal faces the camera under the hypothesis (the scene cannot show a back
face), which keeps a seen front face from locking onto the model's far side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


def backproject(depth: np.ndarray, K: np.ndarray, box_xyxy, stride: int = 1,
                max_depth: float = 10.0) -> np.ndarray:
    """(N, 3) camera-frame points [m] of the valid depth pixels inside a box.

    Args:
        depth: (H, W) depth [m] along the optical axis (0, nan or inf = no reading).
        K: (3, 3) intrinsics [px].
        box_xyxy: (4,) box (x0, y0, x1, y1) [px], clipped to the image; x1/y1 exclusive.
        stride: take every ``stride``-th pixel in u and v.
        max_depth: readings beyond this [m] are dropped.
    """
    h, w = depth.shape
    x0, y0, x1, y1 = (int(round(float(v))) for v in box_xyxy)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x1 <= x0 or y1 <= y0:
        return np.zeros((0, 3))
    vs, us = np.mgrid[y0:y1:stride, x0:x1:stride]  # [h', w']
    z = depth[vs, us].astype(np.float64)
    ok = np.isfinite(z) & (z > 0) & (z < max_depth)
    u, v, z = us[ok], vs[ok], z[ok]
    return np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], axis=1)  # [N, 3]


@dataclass(frozen=True)
class Plane:
    """``normal . x + offset = 0`` in the camera frame; ``normal`` is a unit vector pointing
    toward the camera (the camera centre has signed distance ``offset`` > 0)."""

    normal: np.ndarray
    offset: float

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) distance [m] of (N, 3) points, positive on the camera's side."""
        return points @ self.normal + self.offset


def fit_plane_ransac(points: np.ndarray, rng: np.random.Generator, threshold: float = 0.005,
                     iterations: int = 200, min_inliers: int = 50) -> tuple[Plane | None, np.ndarray]:
    """The dominant plane of (N, 3) points by RANSAC (Fischler & Bolles, CACM 1981), refit by
    least squares on its inliers. Returns (plane or None when it has < ``min_inliers``
    inliers, (N,) bool inlier mask)."""
    n = len(points)
    if n < max(3, min_inliers):
        return None, np.zeros(n, bool)
    idx = rng.integers(0, n, size=(iterations, 3))
    a, b, c = points[idx[:, 0]], points[idx[:, 1]], points[idx[:, 2]]  # [I, 3] each
    normals = np.cross(b - a, c - a)  # [I, 3]
    norms = np.linalg.norm(normals, axis=1)
    good = norms > 1e-9  # drop collinear samples
    if not good.any():
        return None, np.zeros(n, bool)
    normals, a = normals[good] / norms[good, None], a[good]
    offsets = -(normals * a).sum(axis=1)  # [I']
    counts = (np.abs(points @ normals.T + offsets) < threshold).sum(axis=0)  # [I']
    best = int(np.argmax(counts))
    inliers = np.abs(points @ normals[best] + offsets[best]) < threshold
    if inliers.sum() < min_inliers:
        return None, inliers
    centre = points[inliers].mean(axis=0)
    normal = np.linalg.svd(points[inliers] - centre, full_matrices=False)[2][2]  # least-squares normal
    offset = -float(normal @ centre)
    if offset < 0:  # orient toward the camera (the origin)
        normal, offset = -normal, -offset
    plane = Plane(normal, offset)
    return plane, np.abs(plane.signed_distance(points)) < threshold


def _skew_rotation(w: np.ndarray) -> np.ndarray:
    """(H, 3) rotation vectors -> (H, 3, 3) rotation matrices (Rodrigues)."""
    theta = np.linalg.norm(w, axis=1)[:, None, None]  # [H, 1, 1]
    k = w / np.maximum(theta[:, :, 0], 1e-12)  # [H, 3]
    Kx = np.zeros((len(w), 3, 3))
    Kx[:, 0, 1], Kx[:, 0, 2], Kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    Kx = Kx - Kx.transpose(0, 2, 1)
    return np.eye(3) + np.sin(theta) * Kx + (1 - np.cos(theta)) * Kx @ Kx


class ModelCloud:
    """An object's surface as dense samples with outward normals and a k-d tree (model frame).

    Args:
        mesh: ``trimesh.Trimesh`` [m], model frame.
        count: surface samples.
        seed: sampling seed.
    """

    def __init__(self, mesh, count: int = 4000, seed: int = 0) -> None:
        import trimesh

        points, faces = trimesh.sample.sample_surface(mesh, count, seed=seed)
        self.points = np.ascontiguousarray(points, dtype=np.float64)  # [M, 3]
        self.normals = np.asarray(mesh.face_normals, dtype=np.float64)[faces]  # [M, 3]
        self.normal_offsets = (self.points * self.normals).sum(axis=1)  # [M] n . q
        self.tree = cKDTree(self.points)


def icp_point_to_plane(scene: np.ndarray, model: ModelCloud, T_cam_obj: np.ndarray, max_dist: float,
                       iterations: int = 20, k: int = 4, damping: float = 1e-6) -> np.ndarray:
    """Refine H pose hypotheses by point-to-plane ICP of the scene cloud onto the model.

    Each iteration matches every scene point to the nearest of its ``k`` nearest model points
    whose normal faces the camera, drops matches farther than ``max_dist``, and takes one
    damped Gauss-Newton step on sum_i (n_i . (R p_i + t - q_i))^2 over (R, t) = T_obj_cam.

    Args:
        scene: (N, 3) scene points, camera frame [m].
        model: the object's :class:`ModelCloud`.
        T_cam_obj: (H, 4, 4) initial hypotheses.
        max_dist: correspondence cut-off [m].
        iterations: Gauss-Newton steps.
        k: model neighbours searched per scene point for a camera-facing one.
        damping: Levenberg-Marquardt damping on the 6x6 normal equations.
    Returns:
        (H, 4, 4) refined ``T_cam_obj``.
    """
    T = np.linalg.inv(T_cam_obj)  # [H, 4, 4] T_obj_cam
    for _ in range(iterations):
        R, t = T[:, :3, :3], T[:, :3, 3]
        p = np.einsum("hij,nj->hni", R, scene) + t[:, None, :]  # [H, N, 3] scene in model frame
        q, nrm, w = match_facing(p, T, model, max_dist, k)
        r = ((p - q) * nrm).sum(axis=2)  # [H, N] point-to-plane residuals
        J = np.concatenate([np.cross(p, nrm), nrm], axis=2)  # [H, N, 6] d r / d (omega, dt)
        Jw = J * w[:, :, None]
        A = np.einsum("hni,hnj->hij", Jw, J) + damping * np.eye(6)  # [H, 6, 6]
        b = -np.einsum("hni,hn->hi", Jw, r)  # [H, 6]
        x = np.linalg.solve(A, b[:, :, None])[:, :, 0]  # [H, 6]
        dR = _skew_rotation(x[:, :3])  # [H, 3, 3]
        step = np.tile(np.eye(4), (len(T), 1, 1))
        step[:, :3, :3], step[:, :3, 3] = dR, x[:, 3:]
        T = step @ T
    return np.linalg.inv(T)


def match_facing(p: np.ndarray, T_obj_cam: np.ndarray, model: ModelCloud, max_dist: float, k: int = 4):
    """For (H, N, 3) scene points in the model frame: the matched model point (H, N, 3), its
    normal (H, N, 3), and a (H, N) weight (1 = camera-facing match within ``max_dist``)."""
    H, N, _ = p.shape
    _, idx = model.tree.query(p.reshape(-1, 3), k=k, distance_upper_bound=max_dist)  # [H*N, k]
    idx = idx.reshape(H, N, k)
    found = idx < len(model.points)
    idx = np.where(found, idx, 0)
    # The camera centre in the model frame is c = T_obj_cam.t; a model point q is seen when
    # its normal points toward it: n . (c - q) > 0, i.e. n . c > n . q.
    cam = T_obj_cam[:, :3, 3]  # [H, 3]
    toward = cam @ model.normals.T - model.normal_offsets  # [H, M]
    facing = np.take_along_axis(toward, idx.reshape(H, -1), axis=1).reshape(H, N, k) > 0
    ok = found & facing
    first = np.argmax(ok, axis=2)[:, :, None]  # [H, N, 1] nearest camera-facing neighbour
    pick = np.take_along_axis(idx, first, axis=2)[:, :, 0]
    w = np.take_along_axis(ok, first, axis=2)[:, :, 0].astype(np.float64)
    return model.points[pick], model.normals[pick], w
