"""What a closed-loop episode costs against an open one, side by side in one process, and the
share of it spent rendering the loop's frames (not a test).

    MUJOCO_GL=egl python perf/closed_loop_cost.py [--episodes 10] [--estimator oracle|noisy|t6d] [--motion slide:0.05]

Episodes: ``benchmark.worker.run_episode`` (the benchmark's own path, its env, ``kinect`` depth
noise, ``d435`` RGB noise), the same (object, seed) run open, closed on the scene camera and closed
on the wrist camera, interleaved; objects cycle through the library (the shipped checkpoint's
five for ``t6d``). The first episode of each object is run once before timing (a worker's
per-object preparation). Printed per loop: median wall time per episode, its ratio to the open
loop's, median frames estimated, and the median share of the wall time spent rendering the
loop's frames (``render_time``; the estimator's own time is ``estimate_time``). The oracles read
no images, so the benchmark's env draws only their frames' instance masks; ``t6d`` reads RGB, so every
frame is drawn in full.

Measured: see docs/closed_loop.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmark.scenarios.loops import ClosedLoop, OpenLoop  # noqa: E402  (after the path above)

LOOPS = (("open", OpenLoop()), ("closed scene", ClosedLoop(camera="scene")), ("closed wrist", ClosedLoop(camera="wrist")))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--estimator", choices=["oracle", "noisy", "t6d"], default="oracle")
    parser.add_argument("--motion", default="none")
    args = parser.parse_args()

    from benchmark.grid import EpisodeSpec, EstimatorSpec
    from benchmark.scenarios.motion import Motion
    from benchmark.scenarios.single import SingleObject
    from benchmark.worker import init_worker, library, run_episode

    init_worker()
    if args.estimator == "t6d":
        from t6d.shipped import shipped_card, shipped_checkpoint_for, shipped_score_threshold

        ids = sorted(int(i) for i in shipped_card()["objects"])
        checkpoint = str(shipped_checkpoint_for({i: library().by_id(i).name for i in ids}))
        estimator = EstimatorSpec("t6d", checkpoint=checkpoint, score_threshold=shipped_score_threshold())
    else:
        ids = [i for i in library().obj_ids if i not in (1, 16)]  # the master chef can, the wood block: wider than the stroke
        estimator = EstimatorSpec("noisy", 10.0, 10.0) if args.estimator == "noisy" else EstimatorSpec("oracle")
    base = dict(depth_noise="kinect", rgb_noise="d435", motion=Motion(args.motion))
    warmed = set()
    rows = {name: [] for name, _ in LOOPS}
    for n in range(args.episodes):
        obj = ids[n % len(ids)]
        for name, loop in LOOPS:
            spec = EpisodeSpec(estimator, SingleObject(obj), n, loop=loop, **base)
            if (obj, name) not in warmed:
                run_episode(replace(spec, seed=10_000 + n))
                warmed.add((obj, name))
            rows[name].append(run_episode(spec))
    open_wall = statistics.median(r["wall_time"] for r in rows["open"])
    print(f"{args.estimator}, motion {args.motion}, {args.episodes} episodes per loop "
          f"({library().source}, {rows['open'][0]['gripper']})")
    print(f"{'loop':14s} {'wall [s]':>9s} {'x open':>7s} {'frames':>7s} {'rendering':>10s} {'estimating':>11s} {'success':>8s}")
    for name, rs in rows.items():
        wall = statistics.median(r["wall_time"] for r in rs)
        render = statistics.median(r["render_time"] / r["wall_time"] for r in rs)
        est = statistics.median(r["estimate_time"] / r["wall_time"] for r in rs)
        ok = sum(r["success"] for r in rs)
        print(f"{name:14s} {wall:9.2f} {wall / open_wall:7.2f} {statistics.median(r['n_estimates'] for r in rs):7.0f} "
              f"{100 * render:9.1f}% {100 * est:10.1f}% {ok:4d}/{len(rs)}")


if __name__ == "__main__":
    main()
