"""Stable resting poses of an object on a horizontal plane, and its centre of mass.

Frames: ``T_plane_obj`` puts the object (model frame) at rest on the plane ``z = 0`` of a
frame whose z axis is up, centre of mass over the origin in x-y. Metres. The centre of mass
is that of the object's collision parts at uniform density -- the same mass distribution
MuJoCo simulates (``sim.scene`` computes inertia from the collision geoms only).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.pose import Pose


@dataclass(frozen=True)
class StablePose:
    """T_plane_obj: resting pose (lowest point at z = 0); probability: trimesh's estimate of
    how often a random drop ends in this pose (quasi-static, on the convex hull)."""

    T_plane_obj: Pose
    probability: float


def _maps_onto_itself(tree, sample: np.ndarray, axis: np.ndarray, point: np.ndarray, angle: float,
                      tol: float) -> bool:
    """Whether ``sample`` (N, 3) [m], turned by ``angle`` [rad] about the unit ``axis`` through
    ``point``, lies on the points of ``tree`` within ``tol`` [m] (its 95th percentile distance)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(angle * axis).as_matrix()
    return bool(np.percentile(tree.query((sample - point) @ R.T + point)[0], 95) <= tol)


def rotation_symmetry_order(mesh, axis, point, tol: float = 0.004, max_order: int = 8,
                            n_reference: int = 30000, n_sample: int = 1500) -> int:
    """The order of the shape's rotation symmetry about the line through ``point`` along ``axis``
    (``mesh``'s frame, [m]): 0 when every turn maps the surface onto itself within ``tol`` (tried:
    every k * 2 pi / ``max_order``, and 2 pi / 7, 2 pi / 5: a can about its axis), else the largest
    n <= 6 whose turn by 2 pi / n does (2 for a box about a face's normal), 1 for none.

    "Onto itself": ``n_sample`` points of the surface, turned, lie within ``tol`` of ``n_reference``
    points of it (their 95th percentile distance), both drawn with a fixed seed; the reference is
    dense so that its own spacing (~1 mm on a YCB object) stays well under ``tol``."""
    import trimesh
    from scipy.spatial import cKDTree

    reference = np.asarray(trimesh.sample.sample_surface(mesh, n_reference, seed=0)[0], dtype=np.float64)
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    point = np.asarray(point, dtype=np.float64)
    tree = cKDTree(reference)
    sample = reference[:: max(1, n_reference // n_sample)]
    turns = [2 * np.pi * k / max_order for k in range(1, max_order)] + [2 * np.pi / 7, 2 * np.pi / 5]
    if all(_maps_onto_itself(tree, sample, axis, point, a, tol) for a in turns):
        return 0
    for n in (6, 4, 3, 2):
        if _maps_onto_itself(tree, sample, axis, point, 2 * np.pi / n, tol):
            return n
    return 1


def z_rotation_symmetric(mesh, n: int = 8, tol: float = 0.004) -> np.ndarray | None:
    """The axis point (x, y, 0) [m] if ``mesh`` maps onto itself, within ``tol`` [m], under
    rotations by k * 2 pi / n about the model z axis through its x-y bounding-box centre;
    else None (a can, a bowl: yes; a box: no)."""
    from scipy.spatial import cKDTree

    v = np.asarray(mesh.vertices, dtype=np.float64)
    axis = 0.5 * (v.min(0) + v.max(0))
    axis[2] = 0.0
    tree = cKDTree(v)
    sample = v[:: max(1, len(v) // 2000)]
    z = np.array([0.0, 0.0, 1.0])
    if all(_maps_onto_itself(tree, sample, z, axis, 2 * np.pi * k / n, tol) for k in range(1, n)):
        return axis
    return None


def center_of_mass(obj, settings=None) -> np.ndarray:
    """(3,) centre of mass [m] in the model frame, from the collision parts at uniform density."""
    import trimesh

    if obj.primitive is not None:
        return np.zeros(3)
    total, moment = 0.0, np.zeros(3)
    for v, f in obj.collision_parts(settings):
        hull = trimesh.Trimesh(v, f).convex_hull
        total += hull.volume
        moment += hull.volume * hull.center_mass
    return moment / total if total > 0 else np.asarray(obj.mesh.centroid, dtype=np.float64)


def stable_poses(obj, min_probability: float = 0.01, settings=None) -> list[StablePose]:
    """The object's stable resting poses, most probable first (computed on its convex hull,
    with the collision-part centre of mass). Poses below ``min_probability`` are dropped.

    For a mesh that is rotationally symmetric about its model z axis, the hull's facets split
    one resting pose into many (a tuna can on its side rests on any of ~150 facets of its
    round side, each p < 0.01): poses that differ only by a turn about that axis -- same
    up direction relative to the axis, same height of the centre of mass -- are merged into
    the most probable one with their probabilities summed, before the threshold."""
    hull = obj.mesh.convex_hull
    com = center_of_mass(obj, settings)
    transforms, probs = hull.compute_stable_poses(center_mass=com, sigma=0.0, n_samples=1, threshold=0.0)
    poses = []
    for T, p in zip(transforms, probs):
        pose = Pose.from_matrix(T)
        # Centre the centre of mass over the origin; put the lowest hull vertex at z = 0.
        c = pose.R @ com + pose.t
        z0 = float((np.asarray(hull.vertices) @ pose.R.T + pose.t)[:, 2].min())
        poses.append(StablePose(Pose(pose.R, pose.t - np.array([c[0], c[1], z0])), float(p)))
    poses.sort(key=lambda s: -s.probability)
    if len(poses) > 1 and z_rotation_symmetric(obj.mesh) is not None:
        poses = _merge_turns_about_z(poses, com)
    return [s for s in poses if s.probability >= min_probability]


def _merge_turns_about_z(poses: list[StablePose], com: np.ndarray, cos_tol: float = 0.05,
                         height_tol: float = 0.002) -> list[StablePose]:
    """Merge poses (most probable first) equal up to a turn about the model z axis."""
    groups: list[list] = []  # [representative, up_z, com height, probability]
    for s in poses:
        up_z = float(s.T_plane_obj.R[2, 2])  # world up . model z
        height = float((s.T_plane_obj.R @ com + s.T_plane_obj.t)[2])
        for g in groups:
            if abs(g[1] - up_z) <= cos_tol and abs(g[2] - height) <= height_tol:
                g[3] += s.probability
                break
        else:
            groups.append([s, up_z, height, s.probability])
    merged = [StablePose(g[0].T_plane_obj, g[3]) for g in groups]
    merged.sort(key=lambda s: -s.probability)
    return merged
