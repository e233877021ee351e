"""Parallel-jaw grasp sets of one gripper (the 2F-85 or the Franka Hand, :mod:`envs.robots.geometry`),
computed from an object's mesh and cached on disk.

A grasp is a pose ``T_obj_grasp`` of the gripper's grasp frame (see :mod:`envs.robots.gripper`:
origin at the ``pinch`` site, x = closing axis, z = approach axis) plus the jaw width [m]
it closes to. How a set is made (everything in the object's model frame, metres):

1. Antipodal pairs: surface samples ``p1`` (outward normal ``n1``) cast a ray along ``-n1``;
   the exit point ``p2`` (normal ``n2``) makes a pair when both normals lie within the
   friction cone (half-angle ``atan(mu)``) of the line ``p1 -> p2`` and the distance is
   below the width limit (``max_width``, at most the hand's stroke less 10 mm for pose error).
2. Each pair is expanded over ``n_approach`` approach directions perpendicular to the
   closing axis and ``len(depths)`` contact depths (how far from the fingertip the pads
   meet the object -- shallow depths are what lets the pads pinch thin, flat objects
   lying on the table, e.g. the 16 mm scissors, without the fingertips hitting the table).
3. The gripper is modelled by boxes in the grasp frame (pads, fingers, linkage, palm;
   measured on the Menagerie model, ``HandGeometry.boxes``): model points in the pads'
   strip give the real jaw width and re-centre the grasp between the pads (as the
   prototype's planner did); grasps whose open fingers, linkage or palm would sweep
   through the object on a straight approach are dropped, and so are grasps where what a pad
   touches would not push it back along the closing axis (the resultant of the touched points'
   normals outside the friction cone: a pad on a tapering shoulder squeezes out).
4. Objects flagged symmetric get their grasps expanded over a continuous symmetry about
   the model z axis when the mesh is rotationally symmetric about it (checked), so a pose
   that is correct up to the symmetry still finds the same grasps.

At run time :func:`rank_grasps` maps the set by the *estimated* ``T_world_obj``, drops
grasps that approach from below or put any gripper box under the table top, and ranks by
horizontal distance to the centre of mass, width, approach tilt, depth and table clearance.
"""

from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import asdict, dataclass

import numpy as np

from envs.errors import GraspSetError
from envs.robots.geometry import ROBOTIQ_2F85, HandGeometry
from sim.cache import cache_dir
from sim.pose import Pose
from sim.stable_poses import z_rotation_symmetric
from sim.units import m_to_mm

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class GraspSetConfig:
    """How grasp sets are computed (lengths [m], angles [rad])."""

    n_samples: int = 3000  # surface samples tried as p1
    mu: float = 0.3  # friction coefficient of the cone test (the pads have 0.6-0.7; margin for slip)
    contact_mu: float = 0.5  # cone the resultant of the normals where each pad really touches must lie in
    max_width: float = 0.075  # leave 10 mm of the 2F-85's 85 mm stroke for pose error (never more than a hand's stroke less 10 mm)
    min_width: float = 0.0005  # scanned thin shells: the bowl wall is 0.9 mm, the pitcher 2.9 mm
    n_approach: int = 16  # approach directions per pair (22.5 deg apart)
    depths: tuple[float, ...] = (0.005, 0.012, 0.02)  # contact distance from the fingertip
    max_pairs: int = 300  # pairs kept (spread by farthest-point sampling of their centres)
    margin: float = 0.002  # clearance required between the gripper boxes and the object
    n_cloud: int = 4000  # object surface points used for width and collision
    seed: int = 0
    version: int = 9  # bump to invalidate caches when the algorithm changes


def width_limit(config: GraspSetConfig, hand: HandGeometry) -> float:
    """The widest grasp [m] of ``hand``'s sets: ``config.max_width``, at most its stroke less 10 mm."""
    return min(config.max_width, hand.stroke - 0.010)


@dataclass(frozen=True, eq=False)
class GraspSet:
    """N grasps of one object by ``hand``. R: (N, 3, 3) and t: (N, 3) [m] form ``T_obj_grasp``;
    width: (N,) jaw width [m]; depth: (N,) contact distance from the fingertip [m]."""

    R: np.ndarray
    t: np.ndarray
    width: np.ndarray
    depth: np.ndarray
    hand: HandGeometry = ROBOTIQ_2F85

    def __len__(self) -> int:
        return len(self.width)

    def pose(self, i: int) -> Pose:
        return Pose(self.R[i], self.t[i])

    def transformed(self, T_a_obj: Pose) -> tuple[np.ndarray, np.ndarray]:
        """(R (N, 3, 3), t (N, 3)) of ``T_a_grasp = T_a_obj @ T_obj_grasp``."""
        return np.einsum("ij,njk->nik", T_a_obj.R, self.R), self.t @ T_a_obj.R.T + T_a_obj.t


def _frames(x: np.ndarray, n_approach: int) -> np.ndarray:
    """(P, A, 3, 3) rotations with column x = closing axis and z swept around it."""
    helper = np.where(np.abs(x[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    e1 = np.cross(x, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(x, e1)
    th = np.arange(n_approach) * (2 * np.pi / n_approach)
    z = np.cos(th)[None, :, None] * e1[:, None] + np.sin(th)[None, :, None] * e2[:, None]  # [P, A, 3]
    xx = np.broadcast_to(x[:, None], z.shape)
    y = np.cross(z, xx)
    return np.stack([xx, y, z], axis=-1)  # [P, A, 3, 3] columns x, y, z


def antipodal_pairs(mesh, config: GraspSetConfig, max_width: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centres (P, 3) [m], closing axes (P, 3) unit, widths (P,) [m]) of antipodal pairs on ``mesh``
    no wider than ``max_width`` [m] (None: ``config.max_width``)."""
    import trimesh

    p1, face = trimesh.sample.sample_surface(mesh, config.n_samples, seed=config.seed)
    n1 = mesh.face_normals[face]
    locs, ray, tri = mesh.ray.intersects_location(p1 - 1e-4 * n1, -n1, multiple_hits=False)
    if len(ray) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    a, b, nb = p1[ray], locs, mesh.face_normals[tri]
    d = b - a
    w = np.linalg.norm(d, axis=1)
    u = d / np.maximum(w, 1e-12)[:, None]
    cos_cone = np.cos(np.arctan(config.mu))
    ok = ((w >= config.min_width) & (w <= (config.max_width if max_width is None else max_width))
          & (np.einsum("ij,ij->i", u, -n1[ray]) >= cos_cone) & (np.einsum("ij,ij->i", u, nb) >= cos_cone))
    centres, axes, widths = 0.5 * (a[ok] + b[ok]), u[ok], w[ok]
    if len(centres) > config.max_pairs:
        # Spread over positions *and* closing directions (sign-free), so that the few pairs across
        # a flat object's narrow side are not crowded out by the many through its thickness.
        canon = axes * np.where(axes @ np.array([0.57, 0.61, 0.55]) < 0, -1.0, 1.0)[:, None]
        feats = np.hstack([centres, 0.03 * canon])
        keep = _farthest_points(feats, config.max_pairs, np.random.default_rng(config.seed))
        centres, axes, widths = centres[keep], axes[keep], widths[keep]
    return centres, axes, widths


def _farthest_points(points: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    chosen = [int(rng.integers(len(points)))]
    dist = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(k - 1):
        i = int(dist.argmax())
        chosen.append(i)
        dist = np.minimum(dist, np.linalg.norm(points - points[i], axis=1))
    return np.array(chosen)


def evaluate_frames(cloud: np.ndarray, R: np.ndarray, t: np.ndarray, margin: float,
                    max_width: float, w_pair: np.ndarray | None = None,
                    contact_tol: float = 0.003, normals: np.ndarray | None = None,
                    cos_cone: float = 0.0, hand: HandGeometry = ROBOTIQ_2F85) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Width, re-centred origin and validity of ``hand``'s candidate grasp frames against a point cloud.

    Args:
        cloud: (M, 3) object points [m] (object frame).
        R, t: (N, 3, 3), (N, 3) candidate ``T_obj_grasp`` (origin = pinch site).
        w_pair: (N,) antipodal widths [m]; when given, a grasp is kept only if nothing in the
            pads' strip is wider than its antipodal pair by more than ``contact_tol`` (the pads
            then touch the friction-cone-checked points, not a bulge that squeezes out) and the
            outermost strip points lie ``contact_tol`` inside the pads' length.
        normals: (M, 3) outward normals of ``cloud`` (zero where unknown); with ``w_pair``, the
            resultant of the normals of the points where each pad touches must lie inside the
            friction cone (``cos_cone``) of the closing axis -- a pad on a tapering shoulder
            squeezes out, one on a rounded rim bead holds (:func:`_resultant_in_cone`).
    Returns:
        (width (N,) [m], t_recentred (N, 3) [m], ok (N,) bool).
    """
    n = len(t)
    widths, t_new, ok = np.zeros(n), t.copy(), np.zeros(n, dtype=bool)
    for s in range(0, n, 256):
        sl = slice(s, min(n, s + 256))
        local = np.einsum("nmk,nkj->nmj", cloud[None] - t[sl, None], R[sl])  # [n, M, 3] grasp-frame points
        x, y, z = local[..., 0], local[..., 1], local[..., 2]
        # Pads' strip at the closed position (z range: open base .. closed tip).
        # The pads' strip: where they sweep while closing to about ``w_pair`` (all the way when unknown).
        z_tip = hand.tip_z_closed if w_pair is None else hand.tip_z(w_pair[sl])[:, None] + 0.002
        in_strip = (np.abs(y) <= hand.pad_half_y + margin) & (z >= hand.tip_z_open - hand.pad_length) & (z <= z_tip) \
            & (np.abs(x) <= hand.open_half_width)
        has = in_strip.any(axis=1)
        xmax = np.where(in_strip, x, -np.inf).max(axis=1)
        xmin = np.where(in_strip, x, np.inf).min(axis=1)
        xmax, xmin = np.where(has, xmax, 0.0), np.where(has, xmin, 0.0)  # no strip point: no width, no shift
        w = xmax - xmin
        shift = 0.5 * (xmax + xmin)
        x = x - shift[:, None]  # re-centre between the pads
        ax, ay = np.abs(x), np.abs(y)
        coll = np.zeros(x.shape, dtype=bool)
        for (x0, x1), ymax, (_, z1) in hand.boxes:
            inner = (ax >= x0 - margin) if x0 > 0 else True
            coll |= inner & (ax <= x1 + margin) & (ay <= ymax + margin) & (z <= z1 + margin)
        good = has & (w <= max_width) & (w >= 0.003) & ~coll.any(axis=1)
        if w_pair is not None:
            # Points within 1 mm of either jaw are where the pads touch: some of them must lie
            # inside the pad's length (not only at its very tip or base edge).
            tip = hand.tip_z(w)[:, None]
            inner = (z <= tip - contact_tol) & (z >= tip - hand.pad_length + contact_tol)
            half = 0.5 * w[:, None]
            hi = in_strip & (x >= half - 0.001) & inner
            lo = in_strip & (x <= -half + 0.001) & inner
            good &= (w <= w_pair[sl] + 3 * contact_tol) & hi.any(axis=1) & lo.any(axis=1)
            if normals is not None:
                # Each touched point pushes along its normal; what a pad exerts is their
                # resultant, which must lie inside the friction cone of the closing axis. A pad
                # on a tapering shoulder (all normals tilted one way) squeezes out; one pressed on
                # a rounded bead (a mug's rim lip: normals fanned up and down around the axis)
                # holds. Sign-free per point (some scanned meshes have flipped faces).
                Rs = R[sl]
                good &= _resultant_in_cone(normals, Rs, hi, cos_cone) & _resultant_in_cone(normals, Rs, lo, cos_cone)
        widths[sl], ok[sl] = w, good
        t_new[sl] = t[sl] + shift[:, None] * R[sl][:, :, 0]
    return widths, t_new, ok


def _resultant_in_cone(normals: np.ndarray, R: np.ndarray, touch: np.ndarray, cos_cone: float,
                       min_press: float = 0.5) -> np.ndarray:
    """(N,) whether the points a pad touches push it along the closing axis.

    normals: (M, 3) object-frame normals of the cloud (zero where unknown: hull vertices, left
    out); R: (N, 3, 3) grasp frames; touch: (N, M) the points each grasp's pad touches. In the
    grasp frame, sign-free per point (x >= 0), the resultant of the normals must lie within
    ``cos_cone`` of the closing axis, and their mean x component (the share of the squeeze that
    presses rather than slides) must be at least ``min_press`` -- so that a face tangent to the
    axis, whose normals' x signs are noise, cannot pass by cancelling out."""
    gi, mi = np.nonzero(touch & (np.abs(normals).sum(axis=1) > 0)[None])
    nl = np.einsum("pk,pkj->pj", normals[mi], R[gi])  # [P, 3] grasp-frame normals
    nl *= np.where(nl[:, :1] < 0, -1.0, 1.0)
    n = len(R)
    f = np.stack([np.bincount(gi, weights=nl[:, k], minlength=n) for k in range(3)], axis=1)  # [N, 3]
    count = np.bincount(gi, minlength=n)
    return (count > 0) & (f[:, 0] >= cos_cone * np.linalg.norm(f, axis=1)) & (f[:, 0] >= min_press * count)


def compute_grasp_set(mesh, config: GraspSetConfig = GraspSetConfig(), symmetric: bool = False,
                      hand: HandGeometry = ROBOTIQ_2F85) -> GraspSet:
    """``hand``'s grasp set of ``mesh`` (model frame, metres). See the module docstring."""
    import trimesh

    centres, axes, pair_width = antipodal_pairs(mesh, config, width_limit(config, hand))
    if len(centres) == 0:
        return GraspSet(np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0), hand)
    cloud, face = trimesh.sample.sample_surface(mesh, config.n_cloud, seed=config.seed + 1)
    normals = np.asarray(mesh.face_normals[face])
    hull = np.asarray(mesh.convex_hull.vertices)
    # Hull vertices guard the collision test; their normals are unknown (never in a cone).
    cloud = np.vstack([cloud, hull])
    normals = np.vstack([normals, np.zeros_like(hull)])
    cos_cone = float(np.cos(np.arctan(config.contact_mu)))
    frames = _frames(axes, config.n_approach)  # [P, A, 3, 3]
    P, A = frames.shape[:2]
    gs = _expand_pairs(centres, pair_width, frames, cloud, normals, cos_cone, config, hand)
    if len(gs) == 0:
        # Nothing passes the normals test at the real contacts (the pitcher's 2.9 mm rim and its
        # handle): fall back to the antipodal pairs' own cone test. Sets that pass it strictly
        # are unchanged by this fallback (and so are their caches).
        gs = _expand_pairs(centres, pair_width, frames, cloud, None, cos_cone, config, hand)
    if symmetric:
        gs = expand_over_z_symmetry(gs, mesh)
    log.info("grasp set: %d pairs -> %d grasps", P, len(gs))
    return gs


def _expand_pairs(centres, pair_width, frames, cloud, normals, cos_cone, config, hand: HandGeometry) -> GraspSet:
    """Pairs x approach directions x depths -> the grasps of ``hand`` that pass :func:`evaluate_frames`."""
    P, A = frames.shape[:2]
    tip_z, max_width = hand.tip_z, width_limit(config, hand)
    Rs, ts, ws, ds = [], [], [], []
    for depth in config.depths:
        # Put the pinch so that the contact line lies ``depth`` behind the (closed-at-w) fingertip.
        R = frames.reshape(-1, 3, 3)
        c = np.repeat(centres, A, axis=0)
        w_guess = np.repeat(pair_width, A)
        t = c - (tip_z(w_guess) - depth)[:, None] * R[:, :, 2]
        w, t, ok = evaluate_frames(cloud, R, t, config.margin, max_width, hand=hand)
        # Second pass with the measured width (the fingertip height depends on it).
        t2 = t - (tip_z(w) - tip_z(w_guess))[:, None] * R[:, :, 2]
        w2, t2, ok2 = evaluate_frames(cloud, R, t2, config.margin, max_width, w_pair=w_guess,
                                      normals=normals, cos_cone=cos_cone, hand=hand)
        keep = ok & ok2
        Rs.append(R[keep]), ts.append(t2[keep]), ws.append(w2[keep]), ds.append(np.full(keep.sum(), depth))
    return GraspSet(np.concatenate(Rs), np.concatenate(ts), np.concatenate(ws), np.concatenate(ds), hand)


def expand_over_z_symmetry(gs: GraspSet, mesh, n: int = 8, tol: float = 0.004) -> GraspSet:
    """Copies of the set rotated about the model z axis (through the mesh's xy centre) by
    k * 2 pi / n, if the mesh maps onto itself under those rotations within ``tol`` [m]."""
    axis = z_rotation_symmetric(mesh, n, tol)
    if axis is None:
        return gs  # not rotationally symmetric about z: keep the set as is
    Rs, ts = [gs.R], [gs.t]
    for k in range(1, n):
        a = 2 * np.pi * k / n
        Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
        R, t = gs.transformed(Pose(Rz, axis - Rz @ axis))
        Rs.append(R), ts.append(t)
    return GraspSet(np.concatenate(Rs), np.concatenate(ts), np.tile(gs.width, n), np.tile(gs.depth, n), gs.hand)


# -- cache ------------------------------------------------------------------------------------
def grasp_set_for(obj, config: GraspSetConfig = GraspSetConfig(), hand: HandGeometry = ROBOTIQ_2F85) -> GraspSet:
    """``hand``'s grasp set of a ``sim.object_model.ObjectModel``, from ``cache_dir("grasps")`` or
    computed. An object the hand cannot grasp raises :class:`GraspSetError`; that verdict is
    cached too (an empty set), so no process computes it twice."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(obj.mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(obj.mesh.faces, dtype=np.int64).tobytes())
    h.update(repr(sorted(asdict(config).items())).encode())
    h.update(repr(bool(obj.symmetric)).encode())
    if hand != ROBOTIQ_2F85:  # the 2F-85's sets keep the keys they had before there were two hands
        h.update(hand.shape_key().encode())
    path = cache_dir("grasps") / f"{obj.name}_{h.hexdigest()[:16]}.npz"
    gs = None
    if path.is_file():
        try:
            with np.load(path) as f:
                gs = GraspSet(f["R"], f["t"], f["width"], f["depth"], hand)
        except (OSError, KeyError, ValueError) as e:
            log.warning("grasp cache %s unreadable (%s); recomputing", path, e)
    if gs is None:
        gs = compute_grasp_set(obj.mesh, config, symmetric=bool(obj.symmetric), hand=hand)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")  # per process: parallel workers
        np.savez_compressed(tmp, R=gs.R, t=gs.t, width=gs.width, depth=gs.depth)
        tmp.replace(path)
    if len(gs) == 0:
        raise GraspSetError(f"{obj.name}: no antipodal grasp of width <= {float(m_to_mm(width_limit(config, hand))):.0f} mm "
                            f"fits the {hand.title} (the object is wider than its stroke every way)")
    return gs


# Objects whose missing grasp set this process has reported, or whose parent process reported it
# for a run (benchmark.run.run_benchmark decides graspability once, before its workers start).
_REPORTED_UNGRASPABLE: set[str] = set()


def report_ungraspable(error: GraspSetError, name: str) -> None:
    """Log ``error`` (object ``name`` has no grasp set) once per object and process."""
    if name not in _REPORTED_UNGRASPABLE:
        _REPORTED_UNGRASPABLE.add(name)
        log.warning("%s", error)


def mark_reported(names) -> None:
    """Objects whose missing grasp set was reported elsewhere (the run's parent process)."""
    _REPORTED_UNGRASPABLE.update(names)


def ungraspable_objects(objects, config: GraspSetConfig = GraspSetConfig(), hand: HandGeometry = ROBOTIQ_2F85) -> list[str]:
    """The names of ``objects`` (``ObjectModel``s) that have no grasp set of ``hand``, each reported
    once; the others' sets land in the disk cache (the workers then read them, none computes one)."""
    out = []
    for obj in objects:
        try:
            grasp_set_for(obj, config, hand)
        except GraspSetError as e:
            report_ungraspable(e, obj.name)
            out.append(obj.name)
    return out


# -- run time ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class RankConfig:
    """Run-time filtering and ranking of grasps (lengths [m])."""

    table_margin: float = 0.002  # every gripper box point stays this far above the table top
    max_approach_up: float = -0.2  # approach z component must be <= this (no grasps from below)
    w_width: float = 0.3  # prototype: distance to the centre of mass + 0.3 x width
    w_com_z: float = 0.2  # vertical offsets from the COM matter less (no torque about gravity)
    w_tilt: float = 0.05  # per radian of approach tilt from straight down
    w_depth: float = 5.0  # per metre of contact depth short of the deepest (shallow = only if needed)
    w_clearance: float = 2.0  # per metre of table clearance short of 1 cm


def _gripper_keypoints(hand: HandGeometry) -> np.ndarray:
    """(K, 3) corner points of ``hand``'s boxes in the grasp frame (back end at ``hand.back_z``)."""
    pts = []
    for (x0, x1), ymax, (_, z1) in hand.boxes:
        for sx in (-1, 1):
            for xx in (x0, x1):
                for yy in (-ymax, ymax):
                    for zz in (hand.back_z, z1):
                        pts.append((sx * xx, yy, zz))
    return np.array(pts)


def rank_grasps(gs: GraspSet, T_world_obj: Pose, com_obj: np.ndarray, table_top_z: float,
                config: RankConfig = RankConfig()) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Feasible grasps in the world, best first.

    Args:
        gs: the object's grasp set.
        T_world_obj: the (estimated) object pose in the world.
        com_obj: (3,) centre of mass in the object frame [m].
        table_top_z: table height [m].
    Returns:
        (indices into ``gs`` (K,), R_world_grasp (K, 3, 3), t_world_grasp (K, 3) [m], score (K,)).
    """
    hand = gs.hand
    R, t = gs.transformed(T_world_obj)
    approach = R[:, :, 2]
    kp = np.einsum("nij,kj->nki", R, _gripper_keypoints(hand)) + t[:, None]  # [N, K, 3]
    # The fingertips after closing to the grasp's width (they swing forward while closing).
    tips = np.stack([np.stack([sx * 0.5 * gs.width, np.full(len(gs), yy), hand.tip_z(gs.width)], axis=1)
                     for sx in (-1, 1) for yy in (-hand.pad_half_y, hand.pad_half_y)], axis=1)  # [N, 4, 3]
    tips = np.einsum("nij,nkj->nki", R, tips) + t[:, None]
    clearance = np.minimum(kp[..., 2].min(axis=1), tips[..., 2].min(axis=1)) - table_top_z
    ok = (approach[:, 2] <= config.max_approach_up) & (clearance >= config.table_margin)
    com = T_world_obj.R @ com_obj + T_world_obj.t
    d = t - com
    tilt = np.arccos(np.clip(-approach[:, 2], -1.0, 1.0))
    score = (np.linalg.norm(d[:, :2], axis=1) + config.w_com_z * np.abs(d[:, 2]) + config.w_width * gs.width
             + config.w_tilt * tilt + config.w_depth * (max(gs.depth.max(initial=0.0), 0.0) - gs.depth)
             + config.w_clearance * np.maximum(0.0, 0.01 - clearance))
    idx = np.flatnonzero(ok)
    idx = idx[np.argsort(score[idx], kind="stable")]
    return idx, R[idx], t[idx], score[idx]
