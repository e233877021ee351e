"""Point-to-plane ICP: the project's scipy ``cKDTree`` version (``t6d.icp.icp_point_to_plane``)
against Open3D's ``registration_icp`` with ``TransformationEstimationPointToPlane`` (the
baseline), and the time of one ``DepthRefiner`` detection.

The case: a YCB object resting on the table in a stable pose, rendered at 640x480 from
0.6-0.9 m; its visible depth pixels (ground-truth mask, for this measurement only) are
back-projected and given Gaussian noise (``--noise-mm``, default 3). Each trial starts from
the true pose turned by 15 deg about a random axis and moved by 15 mm. Both ICPs register the
scene cloud (source) to the same 4,000 model surface samples with normals (target) on the
same schedule: ``--iters`` steps at a 30 mm correspondence cut-off, then as many at 10 mm.
Reported per object: median rotation / translation error, the share of trials ending within
5 deg and 5 mm, the time per registration, and scipy's ratios to Open3D; then the scipy ICP
batched over 80 hypotheses (how the refiner runs it) per hypothesis, and the time of a whole
``DepthRefiner.refine`` (segmentation + hypotheses + both passes + scoring).

Run on one thread (``OMP_NUM_THREADS=1``); Open3D is optional (``pip install open3d``; its
wheel needs ``libusb-1.0``):

    OMP_NUM_THREADS=1 MUJOCO_GL=egl T6D_MODELS_DIR=../shared/ycb python perf/refine_icp.py
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout, uninstalled
os.environ.setdefault("MUJOCO_GL", "egl")

from sim.camera import look_at  # noqa: E402
from sim.collision import CollisionSettings  # noqa: E402
from sim.objects import ObjectLibrary  # noqa: E402
from sim.pose import Pose  # noqa: E402
from sim.render import SceneRenderer  # noqa: E402
from sim.scene import SceneConfig, build_scene  # noqa: E402
from sim.stable_poses import stable_poses  # noqa: E402
from t6d.detection import Detection  # noqa: E402
from t6d.estimators import Estimator  # noqa: E402
from t6d.icp import ModelCloud, icp_point_to_plane  # noqa: E402
from t6d.metrics import rotation_error_deg  # noqa: E402
from t6d.estimators.refine_depth import DepthRefiner  # noqa: E402

HULL = CollisionSettings(method="hull")
DEFAULT_OBJECTS = ("003_cracker_box", "006_mustard_bottle", "011_banana", "025_mug", "035_power_drill")


def render_case(library, obj, seed: int):
    """(rgb, depth, K, T_cam_obj, mask) of ``obj`` resting on the table, one random view."""
    rng = np.random.default_rng(seed)
    config = SceneConfig(collision=HULL)
    poses = stable_poses(obj, settings=HULL)
    T_plane_obj = poses[int(rng.integers(len(poses)))].T_plane_obj
    yaw = Rotation.from_rotvec([0, 0, rng.uniform(0, 2 * np.pi)]).as_matrix()
    T_world_obj = Pose(yaw, [0.0, 0.0, config.table_top_z]) @ T_plane_obj
    scene = build_scene(library, rng, config, obj_ids=[obj.obj_id], poses=[T_world_obj])
    el, az, d = rng.uniform(0.5, 1.1), rng.uniform(0, 2 * np.pi), rng.uniform(0.6, 0.9)
    eye = T_world_obj.t + d * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    scene.set_camera(look_at(eye, T_world_obj.t))
    with SceneRenderer(scene, shadows=False, full_masks=False) as renderer:
        f = renderer.render()
    (gt,) = f.objects
    return f.rgb, f.depth, f.K, gt.T_cam_obj, gt.mask_visib


def perturbed(T: Pose, rng, mm=15.0, deg=15.0) -> Pose:
    axis, shift = rng.normal(size=3), rng.normal(size=3)
    R = Rotation.from_rotvec(np.deg2rad(deg) * axis / np.linalg.norm(axis)).as_matrix()
    return Pose(R @ T.R, T.t + 1e-3 * mm * shift / np.linalg.norm(shift))


def cloud_of(depth, K, mask):
    v, u = np.nonzero(mask & (depth > 0))
    z = depth[v, u].astype(np.float64)
    return np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], axis=1)


def scipy_icp(scene, model, T0, iters):
    T = icp_point_to_plane(scene, model, T0.as_matrix()[None], 0.03, iters)
    return icp_point_to_plane(scene, model, T, 0.01, iters)[0]


def open3d_icp(o3d, source, target, T0, iters):
    """Open3D registers source (scene) onto target (model): its transform is T_obj_cam."""
    reg = o3d.pipelines.registration
    est = reg.TransformationEstimationPointToPlane()
    T = np.linalg.inv(T0.as_matrix())
    for dist in (0.03, 0.01):
        crit = reg.ICPConvergenceCriteria(relative_fitness=0.0, relative_rmse=0.0, max_iteration=iters)
        T = reg.registration_icp(source, target, dist, T, est, crit).transformation
    return np.linalg.inv(T)


class _Fixed(Estimator):
    def __init__(self, det):
        self.det = det

    def estimate(self, rgb, depth, K):
        return [self.det]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", nargs="*", default=None, help="names (default: five YCB objects, or the stand-ins)")
    ap.add_argument("--views", type=int, default=3, help="rendered views per object")
    ap.add_argument("--trials", type=int, default=10, help="perturbed starts per view")
    ap.add_argument("--iters", type=int, default=15, help="ICP steps per correspondence cut-off")
    ap.add_argument("--noise-mm", type=float, default=3.0)
    args = ap.parse_args()
    try:
        import open3d as o3d

        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    except ImportError:
        o3d = None
        print("open3d not installed: scipy figures only")
    library = ObjectLibrary.from_env()
    names = args.objects or [n for n in DEFAULT_OBJECTS if n in library] or library.names[:3]
    rng = np.random.default_rng(0)
    print(f"{'object':22s} {'lib':6s} {'rot med':>8s} {'trans med':>9s} {'<5deg&5mm':>9s} {'ms/reg':>7s}")
    totals = {"scipy": [], "open3d": []}
    refine_ms, batched_ms, o3d_coarse_ms = [], [], []
    for name in names:
        obj = library.by_name(name)
        model = ModelCloud(obj.mesh, count=4000, seed=obj.obj_id)
        if o3d is not None:
            target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model.points))
            target.normals = o3d.utility.Vector3dVector(model.normals)
        res = {"scipy": [], "open3d": []}
        for view in range(args.views):
            rgb, depth, K, T_gt, mask = render_case(library, obj, 1000 * obj.obj_id + view)
            noisy = depth + rng.normal(0, 1e-3 * args.noise_mm, depth.shape).astype(np.float32) * (depth > 0)
            scene = cloud_of(noisy, K, mask)
            scene = scene[rng.choice(len(scene), min(1000, len(scene)), replace=False)]
            if o3d is not None:
                source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scene))
            for _ in range(args.trials):
                T0 = perturbed(T_gt, rng)
                runs = [("scipy", lambda: scipy_icp(scene, model, T0, args.iters))]
                if o3d is not None:
                    runs.append(("open3d", lambda: open3d_icp(o3d, source, target, T0, args.iters)))
                for lib, fn in runs:
                    t = time.perf_counter()
                    T = fn()
                    dt = time.perf_counter() - t
                    res[lib].append((rotation_error_deg(T[:3, :3], T_gt.R), 1000 * np.linalg.norm(T[:3, 3] - T_gt.t), dt))
            # The refiner's use: 80 hypotheses batched, 8 steps on 150 points.
            hyps = np.stack([perturbed(T_gt, rng, 30, 40).as_matrix() for _ in range(80)])
            sub = scene[:150]
            t = time.perf_counter()
            icp_point_to_plane(sub, model, hyps, 0.03, 8)
            batched_ms.append(1000 * (time.perf_counter() - t) / 80)
            if o3d is not None:  # the same coarse job, one hypothesis at a time
                small = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sub))
                reg = o3d.pipelines.registration
                crit = reg.ICPConvergenceCriteria(relative_fitness=0.0, relative_rmse=0.0, max_iteration=8)
                t = time.perf_counter()
                for h in hyps:
                    reg.registration_icp(small, target, 0.03, np.linalg.inv(h),
                                         reg.TransformationEstimationPointToPlane(), crit)
                o3d_coarse_ms.append(1000 * (time.perf_counter() - t) / 80)
            ys, xs = np.nonzero(mask)
            box = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], dtype=np.float64)
            refiner = DepthRefiner(_Fixed(Detection(obj.obj_id, 1.0, perturbed(T_gt, rng), box)), library, collision=HULL)
            refiner.estimate(rgb, noisy, K)  # first call builds the model cloud and stable poses
            t = time.perf_counter()
            refiner.estimate(rgb, noisy, K)
            refine_ms.append(1000 * (time.perf_counter() - t))
        for lib, rows in res.items():
            if rows:
                a = np.array(rows)
                totals[lib].append(a)
                ok = ((a[:, 0] < 5) & (a[:, 1] < 5)).mean()
                print(f"{name:22s} {lib:6s} {np.median(a[:, 0]):7.2f}d {np.median(a[:, 1]):7.2f}mm {100 * ok:8.0f}% "
                      f"{1000 * a[:, 2].mean():7.1f}")
    summary = {lib: np.concatenate(v) for lib, v in totals.items() if v}
    for lib, a in summary.items():
        ok = ((a[:, 0] < 5) & (a[:, 1] < 5)).mean()
        print(f"{'ALL':22s} {lib:6s} {np.median(a[:, 0]):7.2f}d {np.median(a[:, 1]):7.2f}mm {100 * ok:8.0f}% "
              f"{1000 * a[:, 2].mean():7.1f}")
    if "open3d" in summary:
        s, o = summary["scipy"], summary["open3d"]
        print(f"ratio scipy/open3d: time {s[:, 2].mean() / o[:, 2].mean():.2f}x, median rotation error "
              f"{np.median(s[:, 0]) / np.median(o[:, 0]):.2f}x, median translation error "
              f"{np.median(s[:, 1]) / np.median(o[:, 1]):.2f}x")
    print(f"scipy ICP batched over 80 hypotheses (150 points, 8 steps): {np.mean(batched_ms):.2f} ms per hypothesis")
    if o3d_coarse_ms:
        print(f"open3d, the same 80 hypotheses one by one: {np.mean(o3d_coarse_ms):.2f} ms per hypothesis "
              f"(scipy batched / open3d: {np.mean(batched_ms) / np.mean(o3d_coarse_ms):.2f}x)")
    print(f"DepthRefiner.refine, one detection at 640x480: median {np.median(refine_ms):.0f} ms, "
          f"max {np.max(refine_ms):.0f} ms over {len(refine_ms)} views")


if __name__ == "__main__":
    main()
