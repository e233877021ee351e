"""Grasp-set computation with a cold cache: trimesh's Embree ray intersector (``embreex``)
against its rtree one (``rtree``), on every object of the library, same grasp sets.

trimesh picks Embree by itself when ``embreex`` imports; otherwise ``mesh.ray`` is the
pure-numpy triangle intersector that needs ``rtree``. Both are run in this process on fresh
copies of each mesh (the grasp cache is bypassed: ``compute_grasp_set`` directly), interleaved
per object so that load on the machine falls on both alike. Prints per-object seconds, the
totals and the ratio (rtree time / Embree time), and whether both found the same grasps.

    T6D_MODELS_DIR=../shared/ycb python perf/grasp_sets.py
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _timed(mesh, config, symmetric, intersector):
    import trimesh

    m = trimesh.Trimesh(vertices=mesh.vertices.copy(), faces=mesh.faces.copy(), process=False)
    if intersector == "rtree":
        m.ray = trimesh.ray.ray_triangle.RayMeshIntersector(m)
    else:
        m.ray = trimesh.ray.ray_pyembree.RayMeshIntersector(m)
    from envs.grasp_sets import compute_grasp_set

    t0 = time.perf_counter()
    gs = compute_grasp_set(m, config, symmetric=symmetric)
    return time.perf_counter() - t0, gs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--models-dir", default=None, help="default: $T6D_MODELS_DIR, else the stand-ins")
    parser.add_argument("--objects", default="all", help="comma-separated BOP ids, or all")
    args = parser.parse_args()
    from envs.grasp_sets import GraspSetConfig
    from sim.objects import ObjectLibrary

    lib = ObjectLibrary.load(args.models_dir) if args.models_dir else ObjectLibrary.from_env()
    ids = lib.obj_ids if args.objects == "all" else [int(i) for i in args.objects.split(",")]
    config = GraspSetConfig()
    tot = {"embree": 0.0, "rtree": 0.0}
    same = True
    print(f"{'object':28s} {'embree s':>9s} {'rtree s':>9s} {'ratio':>6s} grasps")
    for i in ids:
        obj = lib.by_id(i)
        row = {}
        for which in ("embree", "rtree"):
            row[which] = _timed(obj.mesh, config, bool(obj.symmetric), which)
            tot[which] += row[which][0]
        (te, ge), (tr, gr) = row["embree"], row["rtree"]
        match = len(ge) == len(gr) and (len(ge) == 0 or np.allclose(ge.t, gr.t, atol=1e-4))
        same &= match
        print(f"{obj.name:28s} {te:9.2f} {tr:9.2f} {tr / te:6.2f} {len(ge)} / {len(gr)}{'' if match else '  DIFFER'}")
    print(f"{'total':28s} {tot['embree']:9.2f} {tot['rtree']:9.2f} {tot['rtree'] / tot['embree']:6.2f}")
    print(f"baseline = Embree (embreex); ratio = rtree time / Embree time; same grasp sets: {same}")


if __name__ == "__main__":
    main()
