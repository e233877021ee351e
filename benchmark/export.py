"""``t6d bench export``: the benchmark's episodes as a BOP split, for an estimator that runs
elsewhere; its BOP19 results CSV comes back as ``t6d bench --estimator bop:results.csv``
(:mod:`t6d.estimators.bop_replay`).

Mapping (documented, fixed): one BOP scene per object and one image per seed,
``scene_id = obj_id``, ``im_id = seed`` -- an episode is (object, seed) and its scene does not
depend on the estimator. Layout (``sim.bop``'s, split ``test``)::

    OUT/camera.json, OUT/export_info.json (grid, robot, depth noise, the mapping)
    OUT/models/models_info.json, obj_%06d.ply          (mm)
    OUT/test_targets_bop19.json                        (one target per image: the episode's object)
    OUT/test/<obj_id:06d>/rgb/<seed:06d>.png           (the estimator's rgb, bit-identical)
    OUT/test/<obj_id:06d>/depth/<seed:06d>.png         (uint16, depth_scale 0.1 mm: quantised)
    OUT/test/<obj_id:06d>/depth_exact/<seed:06d>.npy   (float32 [m], bit-identical; not BOP)
    OUT/test/<obj_id:06d>/scene_camera.json, scene_gt.json, scene_gt_info.json, mask/, mask_visib/

The images are the frame an image-reading estimator receives at the start of the episode
(``reset``), with the run's depth noise, whatever the estimator the export's env holds: its env
renders every frame in full (images and unoccluded silhouettes), and its RGB and depth are those
the benchmark's env renders for such an estimator. A replay is open loop: one frame per episode; closed loop needs a live
estimator (a plug-in, or ``t6d serve`` and ``remote:tcp://...``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

EXPORT_SPLIT = "test"
MAPPING = "scene_id = obj_id, im_id = seed"


def export_episodes(out: str | Path, obj_ids: list[int], seeds: list[int], models_dir: str | None = None,
                    depth_noise: str = "off", robot: str = "2f85", gripper: str = "auto",
                    rgb_noise: str = "off", estimator=None, bop19_out: str | Path | None = None,
                    gripper_model: str = "2f85") -> Path:
    """Write the episodes (object x seed) of a benchmark grid as a BOP split into ``out``; with
    ``estimator`` (a ``benchmark.grid.EstimatorSpec``) also its BOP19 results CSV on the exported
    frames into ``bop19_out`` (:func:`estimate_rows`' rules)."""
    from benchmark import worker
    from envs.robots.gripper import resolve_gripper
    from sim.bop import SceneWriter, write_camera_json, write_models

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    worker.init_worker(models_dir, "cpu", 1, robot, resolve_gripper(gripper, hand=gripper_model).kind,
                       gripper_model=gripper_model)
    library = worker.library()
    # Not the benchmark's own env: that one renders no images for the oracle it holds. The full
    # render is the frame an image-reading estimator receives in the episode, bit for bit
    # (tests/test_bench_export.py), with the full silhouettes BOP's mask/ and gt_info need.
    env = worker.task_env(depth_noise, rgb_noise=rgb_noise, export=True)
    task = env.unwrapped
    task.estimator = None if estimator is None else worker._estimator(estimator)
    targets, rows = [], []
    for obj_id in obj_ids:
        scene_dir = out / EXPORT_SPLIT / f"{obj_id:06d}"
        writer = SceneWriter(scene_dir)
        (scene_dir / "depth_exact").mkdir(exist_ok=True)
        for seed in seeds:
            frame = episode_frame(env, obj_id, seed)
            if task.estimator is not None:
                rows += estimate_rows(task, frame, obj_id, seed)
            writer.add(seed, frame)
            np.save(scene_dir / "depth_exact" / f"{seed:06d}.npy", np.asarray(frame.depth, dtype=np.float32))
            targets.append({"im_id": int(seed), "inst_count": 1, "obj_id": int(obj_id), "scene_id": int(obj_id)})
        writer.close()
    write_camera_json(out, task.world.scene.intrinsics)
    write_models(out / "models", library)  # every object: the distractors are in scene_gt too
    (out / "test_targets_bop19.json").write_text(json.dumps(targets, indent=1))
    info = {"mapping": MAPPING, "split": EXPORT_SPLIT, "obj_ids": [int(i) for i in obj_ids],
            "seeds": [int(s) for s in seeds], "robot": robot, "gripper": task.world.gripper.label,
            "depth_noise": depth_noise, "rgb_noise": rgb_noise, "objects": {str(i): library.by_id(i).name for i in obj_ids},
            "depth_png": "uint16, depth_mm = png * depth_scale (0.1 mm steps); depth_exact/*.npy: float32 [m]"}
    (out / "export_info.json").write_text(json.dumps(info, indent=1))
    if bop19_out is not None:
        from sim.bop_results import write_bop19_results

        tmp = Path(str(bop19_out) + ".part")  # never a half-written results file
        write_bop19_results(tmp, rows)
        tmp.replace(bop19_out)
    return out


def estimate_rows(task, frame, obj_id: int, seed: int) -> list:
    """The BOP19 rows of the task env's estimator on the exported ``frame`` of episode (obj_id, seed):
    the estimator was reset by the env's ``reset`` as in the benchmark's episode (so a seeded one,
    the noisy oracle, draws the episode's own poses), and is given what an episode gives it before
    its first estimate (the frame's BOP ids, its context, the ground truth). Every detection is a
    row (``t6d.pose_table.PoseEstimate``), best score first; ``time`` the estimate's wall time [s]. A
    detection that is not a usable pose (``t6d.detection.pose_problem``) is left out: BOP19 files hold poses."""
    import time

    from t6d.detection import pose_problem
    from t6d.estimators import FrameContext
    from t6d.pose_table import PoseEstimate

    est = task.estimator
    est.set_frame_id(obj_id, seed)
    est.set_frame_context(FrameContext(frame.T_world_cam, 0.0, "scene", False))
    start = time.perf_counter()
    dets = task.estimate_frame(frame)
    took = time.perf_counter() - start
    return [PoseEstimate.from_detection(d, obj_id, seed, took)
            for d in sorted(dets, key=lambda d: -d.score) if pose_problem(d.T_cam_obj) is None]


def episode_frame(env, obj_id: int, seed: int):
    """The ``sim.render.Frame`` the estimator sees in the benchmark episode (obj_id, seed)."""
    env.reset(seed=seed, options={"target_obj_id": obj_id})
    return env.unwrapped.frame
