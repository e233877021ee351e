"""Time per frame of the T6D-Direct estimators against the number of objects in view (not a test).

    MUJOCO_GL=egl python perf/objects_in_view.py [--checkpoint C] [--objects-in-view 1,4,8] [--frames 6] [--threads 2]

The network estimates every object in one forward pass (the paper's point: its time does not
grow with the objects); the zoom-in pass (``t6d+zoom``) and the depth refiner (``t6d+depth``)
add work per detection. For each count n, ``--frames`` piles of n objects (``envs.pile``: the
clutter benchmark's own piles, from the checkpoint's objects, ``$T6D_MODELS_DIR``; a single
object is a pile of one) are rendered once with the benchmark's camera noise, and each estimator
estimates every frame ``--repeats`` times after one untimed call. Printed per estimator and n:
the median wall time of one ``estimate`` call [ms], its ratio to n = 1, and the median number
of detections. ``t6d+zoom`` needs a checkpoint trained on crops (its config's ``zoom_crops``) and
is reported as not available otherwise. Run it alone: a loaded CPU inflates every figure.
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

ESTIMATORS = ("t6d", "t6d+zoom", "t6d+depth")


def frames_with(n: int, count: int, pool: list[int], library, seed: int):
    """``count`` rendered frames of piles of ``n`` objects of ``pool``, each with its number in view."""
    import dataclasses

    import numpy as np

    from envs.pile import ClutterConfig
    from envs.world import GraspWorld
    from envs.world_config import WorldConfig
    from sim.depth_noise import parse_depth_noise
    from sim.rgb_noise import parse_rgb_noise

    config = WorldConfig(scene_kind="clutter", depth_noise=parse_depth_noise("kinect"), rgb_noise=parse_rgb_noise("d435"),
                         clutter=dataclasses.replace(ClutterConfig(), n_objects=(n, n), min_visib_fract=0.0,
                                                     min_grasps=0))
    world = GraspWorld(library, config)
    out = []
    try:
        for k in range(count):
            world.build_pile(np.random.default_rng([seed, n, k]), pool)
            frame = world.render(full_masks=False)
            in_view = sum(1 for o in frame.objects if o.px_count_visib > 0)
            out.append((frame, in_view))
    finally:
        world.close()
    return out


def main(argv=None) -> int:
    import torch

    from sim.objects import ObjectLibrary
    from t6d.checkpoint import load_model
    from t6d.errors import T6DError
    from t6d.estimators import make_estimator
    from t6d.shipped import shipped_paths, shipped_score_threshold

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", help="default: the shipped one")
    p.add_argument("--score-threshold", type=float, help="default: the shipped card's")
    p.add_argument("--objects-in-view", default="1,4,8")
    p.add_argument("--frames", type=int, default=6)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=7)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    checkpoint = args.checkpoint or str(shipped_paths()[0])
    threshold = args.score_threshold if args.score_threshold is not None else shipped_score_threshold()
    model = load_model(checkpoint)
    library = ObjectLibrary.from_env()
    pool = [int(i) for i in model.config.obj_ids if int(i) in library]
    counts = [int(c) for c in args.objects_in_view.split(",")]
    frames = {n: frames_with(n, args.frames, pool, library, args.seed) for n in counts}
    print(f"checkpoint {checkpoint} ({len(model.config.obj_ids)} objects), score threshold {threshold:g}, "
          f"{args.threads} threads, {args.frames} frames per count; load average {os.getloadavg()[0]:.2f}")
    print(f"{'estimator':12s} {'in view':>8s} {'ms / frame':>11s} {'ratio':>6s} {'detections':>11s}")
    for name in ESTIMATORS:
        try:
            est = make_estimator(name, model=model, score_threshold=threshold, library=library)
        except (T6DError, ValueError) as e:
            print(f"{name:12s} not available: {e}")
            continue
        base = None
        for n in counts:
            times, dets, seen = [], [], []
            for frame, in_view in frames[n]:
                est.estimate(frame.rgb, frame.depth, frame.K)  # warm-up
                for _ in range(args.repeats):
                    start = time.perf_counter()
                    out = est.estimate(frame.rgb, frame.depth, frame.K)
                    times.append(time.perf_counter() - start)
                dets.append(len(out))
                seen.append(in_view)
            ms = 1000 * statistics.median(times)
            base = base or ms
            print(f"{name:12s} {statistics.median(seen):8.0f} {ms:11.1f} {ms / base:6.2f} {statistics.median(dets):11.0f}")
        est.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
