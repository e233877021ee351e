"""Which collision test a pile's grasp planning should use (issue 52, not a test): each candidate's
per-grasp verdicts against a dense 1 mm reference, and its time per plan as a ratio to today's test
run beside it; then what a whole clutter planning step costs per episode for each obstacle source.

    MUJOCO_GL=egl OMP_NUM_THREADS=1 python perf/collision_test.py [--piles 10] [--repeats 3] [--ray-steps 2,4] [--first-seed 0]

Piles: benchmark pile episodes (``benchmark.worker``'s env, ``Pile(pool=POOL)``, ``kinect`` depth
noise) at the fixed seeds 0, 1, ... (a pile that did not settle is skipped and the next seed taken).
Per pile: the target's feasible grasps at its true pose (``GraspPlanner.plan`` without obstacles),
the neighbours at their true poses, the world's approach start and margin.

Reference: every neighbour mesh's surface sampled at one point per mm^2 (``area / 1 mm^2`` points,
seeded per object; spacing ~1 mm), tested with ``envs.obstacles.gripper_collides`` (the exact box
test) -- a grasp's verdict "collides" or "free".

Candidates (each timed from the neighbours at their poses to the verdicts, structures built inside):
  today       the library's model points (1,500 per object) thinned to 4 mm voxels, ``gripper_collides``
              (the planner's test until this measurement) -- the baseline of every ratio
  library     what the planner tests now: ``envs.obstacles.truth_obstacles`` (each surface sampled
              ``ObstacleConfig.model_spacing`` apart), ``gripper_collides``
  surfSxO     today's test on ``ObjectModel.surface_points(S mm, O)`` (``--surface-steps``): O x
              area / S^2 surface samples thinned to S mm voxels
  kd-surfSxO  the same points behind the kd-tree's sphere prefilter
  vox2        the same points thinned to 2 mm voxels
  kdtree      today's points in ``scipy.spatial.cKDTree``; the swept gripper covered by spheres (its
              bounding box cut into ``KD_CELLS`` cells, each cell's circumscribed sphere), the points in
              them found at once (``sparse_distance_matrix`` against a tree of the spheres' centres),
              then the exact box test on those (grasp, point) pairs only
  o3d-kdtree  the same with ``open3d.geometry.KDTreeFlann`` (one radius query per sphere)
  trimesh-fcl the neighbour meshes in ``trimesh.collision.CollisionManager`` (python-fcl), the swept
              boxes as ``trimesh.creation.box``, ``in_collision_single`` per box and grasp
  fcl         python-fcl directly: the meshes as ``BVHModel``, the boxes as ``fcl.Box`` primitives
  o3d-rays    ``open3d.t.geometry.RaycastingScene`` of the meshes: rays along the approach through the
              swept volume, one per column of a ``--ray-steps`` mm grid over its cross-section
  embree-rays the same rays with trimesh's Embree intersector (``embreex``)
A candidate whose package is missing is skipped and says so.

Printed per candidate: agreement with the reference (% of all grasps with the same verdict; the
worst pile's), the false-free rate (% of all grasps it calls free that collide in the reference: the
dangerous kind) and how many of those touch a neighbour even without the margin ("touching"), the
falsely blocked rate, the piles whose grasp it would execute (its first free one in rank order)
collide in the reference ("chosen hits"), and its time per plan (sum over piles of the best of
``--repeats``; CPU time, which the load inflates less, and wall time) as a ratio to today's.
``today+1mm`` (today's points and test, the margin 1 mm wider) asks whether a wider margin makes up
for the model points' sparseness.

Planning step per episode (``GraspPlanner.collision_scene`` + ``plan``) on the same piles, the noisy
oracle's detections (10 mm, 10 deg, seeded by the pile) of the frame's ground truth, for the
obstacle sources ``poses`` (today's default), ``depth``, ``carved``, and ``truth`` (the oracle's):
the median ms per episode and its ratio to ``poses``; ``none`` is the same plan without obstacles.

Measured (the 9 objects of POOL, piles of 4-8, Menagerie's 2F-85, 2 cores shared with a training run and a benchmark,
OMP_NUM_THREADS=1; two sets of 10 piles, seeds 0-9 and ``--first-seed 100``, 9,428 and 6,328 grasps,
40 % and 61 % of them colliding in the reference; agreement % / false-free % / CPU time ratio):

    today          99.41 / 0.59 / 1.00     98.21 / 1.77 / 1.00   (worst piles 97.6, 96.9; 2 chosen hits)
    today+1mm      99.62 / 0.14 / 0.98     98.86 / 0.77 / 0.94   (worst pile 93.5 in the second set)
    vox2           99.50 / 0.50 / 1.31     98.28 / 1.71 / 1.19
    kdtree         99.41 / 0.59 / 1.25     98.21 / 1.77 / 1.51   (today's verdicts exactly)
    o3d-kdtree     99.41 / 0.59 / 1.81     98.21 / 1.77 / 2.67
    trimesh-fcl    99.93 / 0.00 / 22.8     99.73 / 0.00 / 24.3
    fcl            99.93 / 0.00 / 6.32     99.73 / 0.00 / 9.12
    o3d-rays2      99.93 / 0.02 / 10.4     99.72 / 0.06 / 12.6
    embree-rays2   99.93 / 0.02 / 15.6     99.72 / 0.06 / 19.6
    o3d-rays4      99.94 / 0.04 / 3.81     99.65 / 0.16 / 4.74
    embree-rays4   99.94 / 0.04 / 6.20     99.65 / 0.16 / 7.57

Surface samplings (``ObjectModel.surface_points``), measured after the pile target rule had moved
to them (so the first set's piles hold 8,940 grasps; today's there 99.31 / 0.69 / 1.00):

    surf3x1        99.69 / 0.31 / 3.47     99.02 / 0.95 / 3.21
    surf3x2        99.73 / 0.27 / 5.03     99.65 / 0.35 / 4.87
    surf3x4        99.78 / 0.22 / 6.11     99.48 / 0.51 / 5.41
    surf3.5x4      99.72 / 0.28 / 4.45     99.24 / 0.74 / 4.07
    surf4x4        99.60 / 0.40 / 3.28     99.19 / 0.79 / 2.80   (the planner's: ObstacleConfig.model_spacing)

The cheapest at >= 99 % on both sets is surf4x4; the samplings' seed moves a set's figure by a few
tenths (surf3x1 with another seed: 99.70 / 99.60). As the planner's (``library``, the pile target
rule on it too, so the first set is the 9,428 grasps again): 99.65 / 0.35 / 3.41 and 99.19 / 0.79 /
2.72; the planning step per episode, ``carved``, median 190 and 83 ms CPU (the 1,500 points: 143 and
52), ``poses`` 153 and 49 ms.

Today's test took 48.6 and 28.3 ms CPU per plan under that load. No grasp any candidate wrongly called
free touches a neighbour without the margin: today's misses are clearances of less than 4 mm. The
mesh tests' disagreements are the reference's own misses (fcl's 17 "falsely blocked" grasps of the
second set: 11 collide among 0.3 mm surface points too). Planning step per episode, median CPU ms
(ratio to poses): none 10.5 / 3.8 (0.15x, 0.18x), poses 69.8 / 21.1, depth 86.8 / 35.0 (1.24x,
1.66x), carved 143.3 / 52.1 (2.05x, 2.47x), truth 69.7 / 18.7 (1.00x, 0.89x).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

POOL = (2, 3, 4, 5, 8, 10, 13, 14, 21)  # BOP ycbv ids: cracker, sugar, soup, mustard, gelatin, banana, bowl, mug, brick
DENSE_SPACING = 0.001  # [m] the reference's surface sampling: one point per DENSE_SPACING^2
KD_CELLS = (2, 1, 4)  # the swept gripper's bounding box cut into x, y, z cells, one sphere each


# -- the gripper's swept volume, as gripper_collides tests it ------------------------------------
def swept_boxes(approach_start: float, margin: float):
    """The swept boxes in the grasp frame: ((x_lo, x_hi) on |x| (x_lo -1: any), y half, (z_lo, z_hi))
    exactly as ``envs.obstacles.gripper_collides`` builds them, and the slot's (x half, y half, z_lo);
    the slot's z_hi is the closed fingertips' ``tip_z(width) + margin``."""
    from envs.robots.geometry import ROBOTIQ_2F85 as _H
    FINGER_HALF_Y, FINGER_OUTER_X, GRIPPER_BACK_Z = _H.finger_half_y, _H.finger_outer_x, _H.back_z
    GRIPPER_BOXES = _H.boxes

    swept = [((x0 - margin if x0 > 0 else -1.0, x1 + margin), y + margin,
              (GRIPPER_BACK_Z - approach_start - margin, z1 + margin)) for (x0, x1), y, (_, z1) in GRIPPER_BOXES]
    slot = (FINGER_OUTER_X + margin, FINGER_HALF_Y + margin, GRIPPER_BACK_Z)
    return swept, slot


def solid_boxes(approach_start: float, margin: float):
    """The same volume as solid boxes (lo (3,), hi (3,)) in the grasp frame (the finger box mirrored
    in x), the slot last with its z_hi left to the grasp."""
    swept, (sx, sy, sz) = swept_boxes(approach_start, margin)
    out = []
    for (x0, x1), y, (z0, z1) in swept:
        if x0 > 0:
            out += [(np.array([x0, -y, z0]), np.array([x1, y, z1])), (np.array([-x1, -y, z0]), np.array([-x0, y, z1]))]
        else:
            out.append((np.array([-x1, -y, z0]), np.array([x1, y, z1])))
    out.append((np.array([-sx, -sy, sz]), np.array([sx, sy, np.nan])))
    return out


def slot_top(width, margin):
    from envs.robots.geometry import ROBOTIQ_2F85 as _H
    tip_z = _H.tip_z

    return tip_z(np.asarray(width)) + margin


def pair_hits(points, R, t, width, g, p, approach_start, margin):
    """(len(g),) bool: whether point ``p[i]`` is in grasp ``g[i]``'s swept gripper (the box test of
    ``gripper_collides``, float64, on the given pairs only)."""
    swept, (sx, sy, sz) = swept_boxes(approach_start, margin)
    local = np.einsum("nji,nj->ni", R[g], points[p] - t[g])
    ax, ay, z = np.abs(local[:, 0]), np.abs(local[:, 1]), local[:, 2]
    hit = np.zeros(len(g), dtype=bool)
    for (x0, x1), y, (z0, z1) in swept:
        hit |= (ax >= x0) & (ax <= x1) & (ay <= y) & (z >= z0) & (z <= z1)
    hit |= (ax <= sx) & (ay <= sy) & (z >= sz) & (z <= slot_top(width[g], margin))
    return hit


def cover_spheres(approach_start, margin, cells=KD_CELLS):
    """(M, 3) sphere centres in the grasp frame and their one radius [m]: the swept gripper's bounding
    box cut into ``cells``, the cells that meet a box kept."""
    boxes = solid_boxes(approach_start, margin)
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([np.where(np.isnan(b[1]), slot_top(0.0, margin), b[1]) for b in boxes], axis=0)
    size = (hi - lo) / np.array(cells)
    centres = []
    for i in range(cells[0]):
        for j in range(cells[1]):
            for k in range(cells[2]):
                c_lo = lo + size * (i, j, k)
                c_hi = c_lo + size
                for b_lo, b_hi in boxes:
                    b_hi = np.where(np.isnan(b_hi), hi, b_hi)
                    if np.all(c_lo <= b_hi) and np.all(b_lo <= c_hi):
                        centres.append(0.5 * (c_lo + c_hi))
                        break
    return np.array(centres), 0.5 * float(np.linalg.norm(size)) + 1e-6


def ray_columns(approach_start, margin, step):
    """The rays through the swept gripper in the grasp frame: (C, 2) column (x, y), (C,) top z of
    the swept boxes over it, (C,) whether the slot covers it; every column runs down to the sweep's
    common bottom z (returned last). A grid of ``step`` [m] over the cross-section, edges included."""
    swept, (sx, sy, _) = swept_boxes(approach_start, margin)
    x_max = max(x1 for (_, x1), _, _ in swept)
    y_max = max(y for _, y, _ in swept)
    xs = np.linspace(-x_max, x_max, int(np.ceil(2 * x_max / step)) + 1)
    ys = np.linspace(-y_max, y_max, int(np.ceil(2 * y_max / step)) + 1)
    # the boxes' own edges too, so a thin box is never between two columns
    edges_x = sorted({v for (x0, x1), _, _ in swept for v in (x0, x1, -x1) + ((-x0,) if x0 > 0 else ())} | {sx, -sx})
    edges_y = sorted({v for _, y, _ in swept for v in (y, -y)} | {sy, -sy})
    xs = np.unique(np.concatenate([xs, [e for e in edges_x if abs(e) <= x_max]]))
    ys = np.unique(np.concatenate([ys, edges_y]))
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    X, Y = X.ravel(), Y.ravel()
    ax, ay = np.abs(X), np.abs(Y)
    top = np.full(len(X), -np.inf)
    for (x0, x1), y, (_, z1) in swept:
        inside = (ax >= x0 - 1e-9) & (ax <= x1 + 1e-9) & (ay <= y + 1e-9)
        top[inside] = np.maximum(top[inside], z1)
    keep = np.isfinite(top)
    in_slot = (ax <= sx + 1e-9) & (ay <= sy + 1e-9)
    return np.stack([X, Y], axis=1)[keep], top[keep], in_slot[keep], swept[0][2][0]


# -- the candidates: (case, inputs) -> (N,) bool verdicts -----------------------------------------
def points_at(case, points_of):
    return np.concatenate([T.transform_points(points_of(obj_id)) for obj_id, T in case.neighbours])


def library_test(case):
    """What the planner tests now: ``truth_obstacles`` (surfaces ``model_spacing`` apart)."""
    from envs.obstacles import ObstacleConfig, gripper_collides, truth_obstacles

    objects = [(case.library.by_id(i), T) for i, T in case.neighbours]
    return gripper_collides(truth_obstacles(objects, ObstacleConfig()), case.R, case.t, case.width,
                            case.approach_start, case.margin)


def model_points(case, voxel=0.004):
    """The neighbours' 1,500 model points at their poses, thinned to ``voxel`` cubes (today's)."""
    from sim.object_model import voxel_thin

    return voxel_thin(points_at(case, lambda i: case.library.by_id(i).points), voxel)


def today(case, voxel=0.004, extra_margin=0.0):
    from envs.obstacles import gripper_collides

    pts = model_points(case, voxel)
    return gripper_collides(pts, case.R, case.t, case.width, case.approach_start, case.margin + extra_margin)


def today_1mm(case):
    """Today's, its margin 1 mm wider for the sparse model points (not the reference's margin)."""
    return today(case, extra_margin=0.001)


def vox2(case):
    return today(case, 0.002)


def surface_points(case, spacing, oversample):
    """The neighbours' ``ObjectModel.surface_points(spacing, oversample)`` at their poses."""
    return points_at(case, lambda i: case.library.by_id(i).surface_points(spacing, oversample))


def surface(case, spacing, oversample):
    """Today's box test on the surface points instead of the 1,500 model points."""
    from envs.obstacles import gripper_collides

    return gripper_collides(surface_points(case, spacing, oversample), case.R, case.t, case.width,
                            case.approach_start, case.margin)


def kd_surface(case, spacing, oversample):
    """The same points behind the kd-tree's sphere prefilter (:func:`kdtree`)."""
    return _kd_verdicts(case, surface_points(case, spacing, oversample))


def _sphere_pairs(case, query):
    """(grasp, point) pairs of the points in the cover spheres of each grasp, via ``query(centres,
    radius) -> (sphere index, point index)``; then the exact box test on the pairs."""
    centres, radius = cover_spheres(case.approach_start, case.margin)
    world = (case.t[:, None] + np.einsum("gij,mj->gmi", case.R, centres)).reshape(-1, 3)
    s, p = query(world, radius)
    g = s // len(centres)
    return g, p


def kdtree(case):
    return _kd_verdicts(case, model_points(case))


def _kd_verdicts(case, pts):
    from scipy.spatial import cKDTree

    tree = cKDTree(pts)

    def query(centres, radius):
        pairs = cKDTree(centres).sparse_distance_matrix(tree, radius, output_type="ndarray")
        return pairs["i"].astype(np.int64), pairs["j"].astype(np.int64)

    g, p = _sphere_pairs(case, query)
    out = np.zeros(len(case.t), dtype=bool)
    hit = pair_hits(pts, case.R, case.t, case.width, g, p, case.approach_start, case.margin)
    out[g[hit]] = True
    return out


def o3d_kdtree(case):
    import open3d as o3d

    pts = model_points(case)
    tree = o3d.geometry.KDTreeFlann(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)))

    def query(centres, radius):
        s, p = [], []
        for i, c in enumerate(centres):
            n, idx, _ = tree.search_radius_vector_3d(c, radius)
            if n:
                s.append(np.full(n, i))
                p.append(np.asarray(idx))
        return (np.concatenate(s), np.concatenate(p)) if s else (np.zeros(0, int), np.zeros(0, int))

    g, p = _sphere_pairs(case, query)
    out = np.zeros(len(case.t), dtype=bool)
    hit = pair_hits(pts, case.R, case.t, case.width, g, p, case.approach_start, case.margin)
    out[g[hit]] = True
    return out


def _box_pose(R, t, lo, hi):
    """(4, 4) world pose of a box [lo, hi] of the grasp frame (R, t), and its extents."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t + R @ (0.5 * (lo + hi))
    return T, hi - lo


def trimesh_fcl(case):
    import trimesh

    manager = trimesh.collision.CollisionManager()
    for j, (obj_id, T) in enumerate(case.neighbours):
        manager.add_object(str(j), case.library.by_id(obj_id).mesh, transform=T.as_matrix())
    boxes = solid_boxes(case.approach_start, case.margin)
    fixed = [trimesh.creation.box(extents=hi - lo) for lo, hi in boxes[:-1]]
    out = np.zeros(len(case.t), dtype=bool)
    for i in range(len(case.t)):
        R, t = case.R[i], case.t[i]
        for mesh, (lo, hi) in zip(fixed, boxes[:-1]):
            if manager.in_collision_single(mesh, transform=_box_pose(R, t, lo, hi)[0]):
                out[i] = True
                break
        else:
            lo, hi = boxes[-1]
            hi = np.array([hi[0], hi[1], slot_top(case.width[i], case.margin)])
            T, ext = _box_pose(R, t, lo, hi)
            out[i] = manager.in_collision_single(trimesh.creation.box(extents=ext), transform=T)
    return out


def fcl_direct(case):
    import fcl

    manager = fcl.DynamicAABBTreeCollisionManager()
    objs = []
    for obj_id, T in case.neighbours:
        mesh = case.library.by_id(obj_id).mesh
        m = fcl.BVHModel()
        m.beginModel(len(mesh.vertices), len(mesh.faces))
        m.addSubModel(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int32))
        m.endModel()
        objs.append(fcl.CollisionObject(m, fcl.Transform(T.R, T.t)))
    manager.registerObjects(objs)
    manager.setup()
    boxes = solid_boxes(case.approach_start, case.margin)
    shapes = [(fcl.Box(*(hi - lo)), 0.5 * (lo + hi)) for lo, hi in boxes[:-1]]
    out = np.zeros(len(case.t), dtype=bool)
    request = fcl.CollisionRequest()

    def collides(shape, R, centre):
        data = fcl.CollisionData(request, fcl.CollisionResult())
        manager.collide(fcl.CollisionObject(shape, fcl.Transform(R, centre)), data, fcl.defaultCollisionCallback)
        return data.result.is_collision

    for i in range(len(case.t)):
        R, t = case.R[i], case.t[i]
        if any(collides(box, R, t + R @ c) for box, c in shapes):
            out[i] = True
            continue
        lo, hi = boxes[-1]
        hi = np.array([hi[0], hi[1], slot_top(case.width[i], case.margin)])
        out[i] = collides(fcl.Box(*(hi - lo)), R, t + R @ (0.5 * (lo + hi)))
    return out


def _rays(case, step, chunk=64):
    """Per chunk of grasps: (grasp index (r,), origins (r, 3), directions (r, 3), lengths (r,))."""
    cols, top, in_slot, bottom = ray_columns(case.approach_start, case.margin, step)
    for s in range(0, len(case.t), chunk):
        R, t, w = case.R[s:s + chunk], case.t[s:s + chunk], case.width[s:s + chunk]
        tops = np.where(in_slot[None], np.maximum(top[None], slot_top(w, case.margin)[:, None]), top[None])  # [c, C]
        local = np.concatenate([np.broadcast_to(cols, tops.shape + (2,)), tops[..., None]], axis=2)  # [c, C, 3]
        origins = t[:, None] + np.einsum("gij,gcj->gci", R, local)
        dirs = np.broadcast_to(-R[:, None, :, 2], origins.shape)
        g = np.repeat(np.arange(s, s + len(R)), len(cols))
        yield g, origins.reshape(-1, 3), dirs.reshape(-1, 3), (tops - bottom).ravel()


def o3d_rays(case, step):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for obj_id, T in case.neighbours:
        mesh = case.library.by_id(obj_id).mesh
        scene.add_triangles(o3d.core.Tensor(T.transform_points(mesh.vertices).astype(np.float32)),
                            o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)))
    out = np.zeros(len(case.t), dtype=bool)
    for g, origins, dirs, length in _rays(case, step):
        rays = o3d.core.Tensor(np.concatenate([origins, dirs], axis=1).astype(np.float32))
        t_hit = scene.cast_rays(rays, nthreads=1)["t_hit"].numpy()
        out[g[t_hit <= length]] = True
    return out


def embree_rays(case, step):
    import trimesh
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    parts = [case.library.by_id(obj_id).mesh.copy().apply_transform(T.as_matrix()) for obj_id, T in case.neighbours]
    mesh = trimesh.util.concatenate(parts)
    caster = RayMeshIntersector(mesh)
    out = np.zeros(len(case.t), dtype=bool)
    for g, origins, dirs, length in _rays(case, step):
        _, ray, loc = caster.intersects_id(origins, dirs, multiple_hits=False, return_locations=True)
        dist = np.einsum("ij,ij->i", loc - origins[ray], dirs[ray])
        out[g[ray[dist <= length[ray]]]] = True
    return out


# -- piles -----------------------------------------------------------------------------------------
@dataclasses.dataclass
class Case:
    seed: int
    target: str
    neighbours: list  # (obj_id, T_world_obj) at rest
    R: np.ndarray
    t: np.ndarray
    width: np.ndarray
    approach_start: float
    margin: float
    library: object
    n_free: int = 0


def dense_points(library, cache={}):  # noqa: B006 (one cache per process)
    import trimesh

    def of(obj_id):
        if obj_id not in cache:
            mesh = library.by_id(obj_id).mesh
            n = int(np.ceil(mesh.area / DENSE_SPACING ** 2))
            cache[obj_id] = trimesh.sample.sample_surface(mesh, n, seed=obj_id)[0]
        return cache[obj_id]

    return of


def piles(n_piles: int, repeats: int, first_seed: int = 0):
    """The piles' cases, and per pile the planning step's times [s] by obstacle source."""
    from benchmark.grid import EpisodeSpec, EstimatorSpec
    from benchmark.scenarios.pile import Pile
    from benchmark.worker import _reset_args, init_worker, library, task_env
    from t6d.detection import target_estimate
    from t6d.estimators import NoisyOracleEstimator

    init_worker()
    scene = Pile(pool=POOL, obstacles="carved")  # a source that reads depth: the frame renders it
    env = task_env("kinect", scene=scene)
    task = env.unwrapped
    cases, steps = [], []
    seed = first_seed
    while len(cases) < n_piles and seed < first_seed + 3 * n_piles:
        spec = EpisodeSpec(EstimatorSpec("noisy", 10.0, 10.0), scene, seed, depth_noise="kinect")
        task.estimator = estimator = NoisyOracleEstimator(10.0, 10.0, seed)
        env.reset(**_reset_args(spec))
        world, frame = task.world, task.frame
        seed += 1
        if not world.placement.settled:
            print(f"pile seed {seed - 1}: did not settle, skipped")
            continue
        k, planner, cfg = world.target_k, world.planner, world.config
        T_true = world.scene.T_world_obj(k)
        idx, R, t, _ = planner.plan(T_true, k)
        obj = world.scene.objects[k]
        width = world.prep(obj.obj_id).grasps.width[idx]
        neighbours = [(o.obj_id, world.scene.T_world_obj(j)) for j, o in enumerate(world.scene.objects) if j != k]
        cases.append(Case(seed - 1, obj.name, neighbours, R, t, width, cfg.execution.approach_start,
                          cfg.clutter.obstacles.margin, library()))
        # the planning step per source, as GraspWorld.attempt runs it
        estimator.set_ground_truth(world.ground_truth(frame))
        dets = estimator.estimate(frame.rgb, frame.depth, frame.K)
        est = target_estimate(dets, obj.obj_id)
        T_est = frame.T_world_cam @ est.T_cam_obj if est.usable else T_true
        times = {}
        for r in range(repeats):
            for source in ("none", "poses", "depth", "carved", "truth")[:: 1 if r % 2 == 0 else -1]:
                if source not in ("none", "truth"):
                    planner.config = dataclasses.replace(cfg, clutter=dataclasses.replace(
                        cfg.clutter, obstacles=dataclasses.replace(cfg.clutter.obstacles, source=source)))
                start, cpu = time.perf_counter(), time.process_time()
                obstacles = None if source == "none" else planner.collision_scene(k, frame, dets, source == "truth")
                kept, *_ = planner.plan(T_est, k, obstacles=obstacles)
                elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
                planner.config = cfg
                times[source] = min(times.get(source, np.inf), elapsed)
                times[source + ":cpu"] = min(times.get(source + ":cpu", np.inf), cpu)
                times[source + ":n"] = (0 if obstacles is None else len(obstacles), len(kept))
        steps.append(times)
        print(f"pile seed {seed - 1}: {len(world.scene.objects)} objects, target {obj.name}, {len(idx)} feasible "
              f"grasps; planning step [ms] " + ", ".join(f"{s} {1000 * times[s]:.0f} ({times[s + ':n'][0]} pts, "
                                                          f"{times[s + ':n'][1]} kept)"
                                                          for s in ("none", "poses", "depth", "carved", "truth")),
              flush=True)
    env.close()
    return cases, steps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--piles", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of each candidate per pile (the best counts)")
    ap.add_argument("--ray-steps", default="2,4", help="[mm] the rays' grids over the gripper's cross-section")
    ap.add_argument("--surface-steps", default="3x1,3x4",
                    help="the surf candidates' sampling, MM[xOVERSAMPLE]: ObjectModel.surface_points(MM / 1000, OVERSAMPLE)")
    ap.add_argument("--first-seed", type=int, default=0, help="the first pile seed (a second set of piles)")
    ap.add_argument("--only", default="", help="comma-separated candidates (default all)")
    args = ap.parse_args()
    candidates = {"today": today, "library": library_test, "today+1mm": today_1mm, "vox2": vox2, "kdtree": kdtree, "o3d-kdtree": o3d_kdtree,
                  "trimesh-fcl": trimesh_fcl, "fcl": fcl_direct}
    needs = {"o3d-kdtree": "open3d", "trimesh-fcl": "fcl", "fcl": "fcl"}
    for mm in (float(v) for v in args.ray_steps.split(",") if v):
        candidates[f"o3d-rays{mm:g}"] = lambda c, step=mm / 1000: o3d_rays(c, step)
        candidates[f"embree-rays{mm:g}"] = lambda c, step=mm / 1000: embree_rays(c, step)
        needs.update({f"o3d-rays{mm:g}": "open3d", f"embree-rays{mm:g}": "embreex"})
    for spec in (v for v in args.surface_steps.split(",") if v):
        mm, over = (float(x) for x in (spec.split("x") + ["1"])[:2])
        candidates[f"surf{spec}"] = lambda c, step=mm / 1000, o=over: surface(c, step, o)
        candidates[f"kd-surf{spec}"] = lambda c, step=mm / 1000, o=over: kd_surface(c, step, o)
    for name, module in needs.items():
        try:
            __import__(module)
        except ImportError as e:
            print(f"{name}: skipped ({module} not importable: {e})")
            candidates.pop(name)
    if args.only:
        candidates = {k: v for k, v in candidates.items() if k in args.only.split(",") or k == "today"}

    t0 = time.perf_counter()
    cases, steps = piles(args.piles, args.repeats, args.first_seed)
    print(f"{len(cases)} piles built in {time.perf_counter() - t0:.0f} s")

    from envs.obstacles import gripper_collides

    dense = dense_points(cases[0].library)
    n_total = sum(len(c.t) for c in cases)
    stats = {name: dict(same=0, false_free=0, false_blocked=0, worst=100.0, pile={}, cpu={}, chosen=0,
                      touching=0) for name in candidates}
    ref_time, ref_collide = 0.0, 0
    for case in cases:
        pts = points_at(case, dense)
        start = time.perf_counter()
        ref = gripper_collides(pts, case.R, case.t, case.width, case.approach_start, case.margin, chunk=16)
        ref_time += time.perf_counter() - start
        ref_collide += int(ref.sum())
        line, verdicts = [], {}
        for r in range(args.repeats):
            for name, fn in list(candidates.items())[:: 1 if r % 2 == 0 else -1]:
                st = stats[name]
                if r and st.get("slow"):
                    continue
                start, cpu = time.perf_counter(), time.process_time()
                verdict = fn(case)
                elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
                st["pile"][case.seed] = min(st["pile"].get(case.seed, np.inf), elapsed)
                st["cpu"][case.seed] = min(st["cpu"].get(case.seed, np.inf), cpu)
                st["slow"] = elapsed > 1.0  # one run is enough to rank a candidate this slow
                if r == 0:
                    verdicts[name] = verdict
                    same = verdict == ref
                    st["same"] += int(same.sum())
                    st["false_free"] += int((~verdict & ref).sum())
                    st["false_blocked"] += int((verdict & ~ref).sum())
                    st["worst"] = min(st["worst"], 100 * same.mean() if len(same) else 100.0)
                    line.append(f"{name} {100 * same.mean():.1f}%")
                    free = np.flatnonzero(~verdict)
                    st["chosen"] += int(len(free) > 0 and ref[free[0]])  # the grasp it would execute collides
        # do the grasps called free wrongly touch a neighbour (the reference without margin)?
        wrong = np.flatnonzero(np.logical_or.reduce([~v & ref for v in verdicts.values()]))
        touch = np.zeros(len(ref), dtype=bool)
        touch[wrong] = gripper_collides(pts, case.R[wrong], case.t[wrong], case.width[wrong], case.approach_start, 0.0,
                                        chunk=16)
        for name, st in stats.items():
            st["touching"] += int((touch & ~verdicts[name]).sum())
        print(f"pile seed {case.seed} ({case.target}, {len(case.t)} grasps, {len(pts)} reference points, "
              f"{int(ref.sum())} collide): " + ", ".join(line), flush=True)
    base, base_cpu = sum(stats["today"]["pile"].values()), sum(stats["today"]["cpu"].values())
    print(f"\n{n_total} grasps on {len(cases)} piles, {ref_collide} ({100 * ref_collide / n_total:.1f} %) collide in the "
          f"reference ({DENSE_SPACING * 1000:g} mm surface points; its own test took {ref_time / base:.0f}x today's wall time)")
    print(f"{'candidate':13s} {'agree %':>8s} {'worst pile':>10s} {'false-free %':>12s} {'touching':>8s} "
          f"{'false-blocked %':>15s} {'chosen hits':>11s} {'cpu / today':>11s} {'wall / today':>12s}")
    for name, st in stats.items():
        total, cpu = sum(st["pile"].values()), sum(st["cpu"].values())
        print(f"{name:13s} {100 * st['same'] / n_total:8.2f} {st['worst']:10.1f} {100 * st['false_free'] / n_total:12.2f} "
              f"{st['touching']:8d} {100 * st['false_blocked'] / n_total:15.2f} {st['chosen']:11d} "
              f"{cpu / base_cpu:11.2f} {total / base:12.2f}")
    print(f"(today's: {1000 * base_cpu / len(cases):.1f} ms CPU, {1000 * base / len(cases):.1f} ms wall per plan under "
          f"this load; kd-tree cells {KD_CELLS})")

    print("\nplanning step per episode (collision_scene + plan), noisy oracle 10 mm / 10 deg:")
    base = statistics.median(s["poses:cpu"] for s in steps)
    for source in ("none", "poses", "depth", "carved", "truth"):
        med = statistics.median(s[source] for s in steps)
        cpu = statistics.median(s[source + ":cpu"] for s in steps)
        pts = statistics.median(s[source + ":n"][0] for s in steps)
        print(f"  {source:7s} median {1000 * cpu:7.1f} ms CPU ({cpu / base:5.2f}x poses), {1000 * med:7.1f} ms wall, "
              f"median {pts:.0f} obstacle points")
    print(f"total {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
