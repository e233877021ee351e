"""What a clutter episode costs against a single-object one, side by side in one process, and
what the collision test of planning among neighbours costs by each candidate (not a test).

    MUJOCO_GL=egl python perf/clutter_cost.py [--episodes 12] [--estimator noisy] [--piles 4] [--candidates-only]

Episodes: ``benchmark.worker.run_episode`` (the benchmark's own path, its env, ``kinect`` depth
noise, ``d435`` RGB noise), a single-object episode and a clutter episode (a pile of 4-8 of every
available object) interleaved, seeds 0, 1, ...; the single episode's object cycles through the
library. The first episode of each kind is run once before timing (it pays for the per-object
preparation a worker does once). Printed: median wall time per episode of each kind, their
ratio, and the clutter episode's median share spent in planning (``plan_time``: collision scene
and grasp filtering). ``--estimator``: ``oracle`` (the true collision scene) or ``noisy`` (10 mm,
10 deg: the collision scene from the depth image and the poses).

Candidates (on the collision scenes of the first piles, the ranked grasps of their targets):
``einsum`` (points into each grasp frame with ``numpy.einsum``, float64 -- the first version),
``blas`` (``envs.obstacles.gripper_collides``: one float32 matrix product per chunk of grasps,
pairs pruned before the box tests), ``kdtree`` (``scipy.spatial.cKDTree`` on the points, the box
tests only on the points within the gripper's bounding radius of each grasp), and ``fcl``
(``python-fcl``'s ``BVHModel`` of each neighbour's collision mesh against the gripper's swept
boxes, when python-fcl is installed). Agreement with ``blas`` is printed for each.

Measured (21 YCB-Video objects, Menagerie's 2F-85, oracle, 12 + 12 episodes, 2 shared cores with
a benchmark running beside): single 2.32 s, clutter 6.04 s per episode (2.60x); clutter planning a
median 0.217 s, 3.0 % of its episode. Candidates on 4 piles (1,881 ranked grasps): blas 31.4 ms
per target, einsum 9.50x, kdtree 3.06x, fcl 4.04x (agreeing on 1,779 of 1,881: it tests the
meshes, not their surface points). On the stand-ins' primitive meshes fcl was 0.50x.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _einsum_collides(points, R, t, width, approach_start, margin):
    from envs.robots.geometry import ROBOTIQ_2F85 as _H
    FINGER_HALF_Y, FINGER_OUTER_X, GRIPPER_BACK_Z = _H.finger_half_y, _H.finger_outer_x, _H.back_z
    GRIPPER_BOXES, tip_z = _H.boxes, _H.tip_z
    import numpy as np

    local = np.einsum("nji,npj->npi", R, points[None] - t[:, None])
    ax, ay, z = np.abs(local[..., 0]), np.abs(local[..., 1]), local[..., 2]
    hit = np.zeros(ax.shape, dtype=bool)
    for (x0, x1), y, (_, z1) in GRIPPER_BOXES:
        lo = x0 - margin if x0 > 0 else -1.0
        hit |= (ax >= lo) & (ax <= x1 + margin) & (ay <= y + margin) & (z >= GRIPPER_BACK_Z - approach_start - margin) \
            & (z <= z1 + margin)
    hit |= (ax <= FINGER_OUTER_X + margin) & (ay <= FINGER_HALF_Y + margin) & (z >= GRIPPER_BACK_Z) \
        & (z <= tip_z(width)[:, None] + margin)
    return hit.any(axis=1)


def _kdtree_collides(points, R, t, width, approach_start, margin):
    import numpy as np
    from scipy.spatial import cKDTree

    from envs.obstacles import gripper_collides
    from envs.robots.geometry import ROBOTIQ_2F85

    GRIPPER_BACK_Z = ROBOTIQ_2F85.back_z

    tree = cKDTree(points)
    # every point of the swept gripper lies within this of the middle of its sweep
    half = 0.5 * (approach_start - GRIPPER_BACK_Z + 0.02)
    radius = float(np.hypot(half, np.hypot(0.075, 0.0375))) + margin
    mid = t + (0.5 * (GRIPPER_BACK_Z - approach_start + 0.02)) * R[:, :, 2]
    out = np.zeros(len(t), dtype=bool)
    for i, near in enumerate(tree.query_ball_point(mid, radius)):
        if near:
            out[i] = gripper_collides(points[near], R[i:i + 1], t[i:i + 1], width[i:i + 1], approach_start, margin)[0]
    return out


def _fcl_collides(neighbours, R, t, width, approach_start, margin):
    """python-fcl: each neighbour's collision parts as BVH models; the gripper as its swept boxes."""
    import fcl
    import numpy as np

    from envs.robots.geometry import ROBOTIQ_2F85 as _H
    FINGER_HALF_Y, FINGER_OUTER_X, GRIPPER_BACK_Z = _H.finger_half_y, _H.finger_outer_x, _H.back_z
    GRIPPER_BOXES = _H.boxes

    manager = fcl.DynamicAABBTreeCollisionManager()
    objs = []
    for vertices, faces, T in neighbours:
        m = fcl.BVHModel()
        m.beginModel(len(vertices), len(faces))
        m.addSubModel(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int32))
        m.endModel()
        objs.append(fcl.CollisionObject(m, fcl.Transform(T.R, T.t)))
    manager.registerObjects(objs)
    manager.setup()
    boxes = []  # (size, centre) in the grasp frame
    for (x0, x1), y, (_, z1) in GRIPPER_BOXES:
        z0 = GRIPPER_BACK_Z - approach_start
        if x0 > 0:
            for sx in (-1, 1):
                boxes.append(((x1 - x0 + 2 * margin, 2 * (y + margin), z1 - z0 + 2 * margin),
                              (sx * (x0 + x1) / 2, 0.0, (z0 + z1) / 2)))
        else:
            boxes.append(((2 * (x1 + margin), 2 * (y + margin), z1 - z0 + 2 * margin), (0.0, 0.0, (z0 + z1) / 2)))
    boxes.append(((2 * (FINGER_OUTER_X + margin), 2 * (FINGER_HALF_Y + margin), 0.18), (0.0, 0.0, GRIPPER_BACK_Z + 0.09)))
    shapes = [(fcl.Box(*size), np.array(centre)) for size, centre in boxes]
    out = np.zeros(len(t), dtype=bool)
    request, result = fcl.CollisionRequest(), fcl.CollisionResult()
    for i in range(len(t)):
        for box, c in shapes:
            o = fcl.CollisionObject(box, fcl.Transform(R[i], t[i] + R[i] @ c))
            data = fcl.CollisionData(request, result)
            manager.collide(o, data, fcl.defaultCollisionCallback)
            if data.result.is_collision:
                out[i] = True
                result = fcl.CollisionResult()
                break
    return out


def candidates(n_piles: int = 4) -> None:
    import numpy as np

    from envs.grasp_sets import rank_grasps
    from envs.obstacles import gripper_collides
    from envs.world import GraspWorld
    from envs.world_config import WorldConfig

    world = GraspWorld(config=WorldConfig(scene_kind="clutter"))
    methods = {"einsum": [], "blas": [], "kdtree": [], "fcl": []}
    agree = {m: 0 for m in methods}
    total = 0
    try:
        import fcl  # noqa: F401
    except ImportError:
        methods.pop("fcl")
        print("fcl: python-fcl is not installed (pip install python-fcl) -- skipped")
    for seed in range(n_piles):
        world.build_pile(np.random.default_rng(seed), world.library.obj_ids)
        k, scene = world.target_k, world.scene
        prep = world.prep(scene.objects[k].obj_id)
        idx, R, t, _ = rank_grasps(prep.grasps, scene.T_world_obj(k), prep.com, world.config.scene.table_top_z,
                                   world.config.clutter.rank)
        width = prep.grasps.width[idx]
        points = world.true_obstacles(k)
        neighbours = [(np.concatenate([v for v, _ in o.collision_parts(world.config.scene.collision)]),
                       np.concatenate([f + sum(len(v) for v, _ in o.collision_parts(world.config.scene.collision)[:j])
                                       for j, (_, f) in enumerate(o.collision_parts(world.config.scene.collision))]),
                       scene.T_world_obj(j)) for j, o in enumerate(scene.objects) if j != k]
        ref = None
        for name in list(methods):
            start = time.perf_counter()
            if name == "einsum":
                hit = _einsum_collides(points, R, t, width, 0.2, 0.004)
            elif name == "blas":
                hit = gripper_collides(points, R, t, width, 0.2, 0.004)
            elif name == "kdtree":
                hit = _kdtree_collides(points, R, t, width, 0.2, 0.004)
            else:
                hit = _fcl_collides(neighbours, R, t, width, 0.2, 0.004)
            methods[name].append(time.perf_counter() - start)
            if name == "blas":
                ref = hit
            if ref is not None or name == "einsum":
                agree[name] += int(((ref if ref is not None else hit) == hit).sum())
        total += len(idx)
        print(f"pile {seed}: {scene.objects[k].name}, {len(idx)} grasps, {len(points)} obstacle points", flush=True)
    world.close()
    base = statistics.median(methods["blas"])
    for name, times in methods.items():
        print(f"{name:7s} median {1000 * statistics.median(times):8.1f} ms per target ({statistics.median(times) / base:5.2f}x "
              f"blas); agrees with blas on {agree[name]}/{total} grasps")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=12, help="episodes of each kind")
    ap.add_argument("--estimator", choices=["oracle", "noisy"], default="oracle")
    ap.add_argument("--candidates-only", action="store_true")
    ap.add_argument("--piles", type=int, default=4, help="piles the candidates are timed on")
    args = ap.parse_args()
    candidates(args.piles)
    if args.candidates_only:
        return 0
    from benchmark.grid import EpisodeSpec, EstimatorSpec
    from benchmark.scenarios.pile import Pile
    from benchmark.scenarios.single import SingleObject
    from benchmark.worker import init_worker, library, run_episode

    init_worker()
    est = EstimatorSpec("oracle") if args.estimator == "oracle" else EstimatorSpec("noisy", 10.0, 10.0)
    ids = library().obj_ids
    noise = dict(depth_noise="kinect", rgb_noise="d435")
    single = lambda i: EpisodeSpec(est, SingleObject(ids[i % len(ids)]), i, **noise)  # noqa: E731
    clutter = lambda i: EpisodeSpec(est, Pile(tuple(ids)), i, **noise)  # noqa: E731
    run_episode(single(len(ids) - 1)), run_episode(clutter(10_000))  # warm: first-use preparation
    rows = {"single": [], "clutter": []}
    for i in range(args.episodes):
        for kind, make in (("single", single), ("clutter", clutter))[:: 1 if i % 2 == 0 else -1]:
            r = run_episode(make(i))
            rows[kind].append(r)
            print(f"{kind:7s} seed {i:3d} {r['object']:24s} {r['outcome']:12s} wall {r['wall_time']:6.2f} s  "
                  f"plan {r['plan_time']:6.3f} s", flush=True)
    med = {k: statistics.median(r["wall_time"] for r in v) for k, v in rows.items()}
    share = statistics.median(r["plan_time"] / r["wall_time"] for r in rows["clutter"])
    print(f"median wall time per episode: single {med['single']:.2f} s, clutter {med['clutter']:.2f} s "
          f"({med['clutter'] / med['single']:.2f}x); clutter planning: median "
          f"{statistics.median(r['plan_time'] for r in rows['clutter']):.3f} s, {100 * share:.1f} % of its episode")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
