"""What a place episode costs against a pick episode, side by side in one process, on each robot
(issue 51; not a test).

    MUJOCO_GL=egl OMP_NUM_THREADS=1 python perf/place_cost.py [--episodes 6] [--objects 3,4,5,8,9,21] [--robots 2f85,panda]

Episodes: ``benchmark.worker.run_episode`` (the benchmark's own path and env, the oracle, ``kinect``
depth noise, ``d435`` RGB noise), a pick and a place of the same object and seed interleaved (their
order alternating), seeds 0, 1, ..., the object cycling through ``--objects``. Each robot's first
episode of each task runs once before timing (the per-object preparation a worker does once).
Printed per robot: the median wall time of a whole episode (``run_episode``: the scene built and
settled, rendered, estimated, attempted, recorded) and of its attempt alone (the record's
``wall_time``), the simulated time, each task's and their ratios, and the outcomes.

Measured (real meshes, Menagerie's 2F-85 and Panda, 12 + 12 episodes per robot, the objects above,
2 cores shared with a data generation run): the floating 2F-85 0.35 s per pick episode, 0.54 s per
place (1.55x; simulated 6.1 s and 13.1 s, 2.15x); the Panda 0.62 s and 0.97 s (1.58x; simulated
6.1 s and 14.1 s, 2.31x). Every pick lifted and every place was ``placed``, but one seed whose
target the Panda's arm hid from the scene camera (``no_detection``, both tasks).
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=12, help="pick + place pairs per robot")
    ap.add_argument("--objects", default="3,4,5,8,9,21", help="BOP ycbv ids the episodes cycle through")
    ap.add_argument("--robots", default="2f85,panda", help="--robot values (2f85: the floating mount)")
    args = ap.parse_args()
    from benchmark.grid import EpisodeSpec, EstimatorSpec
    from benchmark.scenarios.pick import Pick
    from benchmark.scenarios.place import Place
    from benchmark.scenarios.single import SingleObject
    from benchmark.worker import init_worker, run_episode

    ids = [int(v) for v in args.objects.split(",")]
    noise = dict(depth_noise="kinect", rgb_noise="d435")
    oracle = EstimatorSpec("oracle")
    for robot in args.robots.split(","):
        init_worker(robot=robot)
        make = {task: (lambda i, t=task: EpisodeSpec(oracle, SingleObject(ids[i % len(ids)]), i, task=t, **noise))
                for task in (Pick(), Place())}
        for m in make.values():
            run_episode(m(10_000))  # warm: the first-use preparation
        rows = {task.name: [] for task in make}
        for i in range(args.episodes):
            for task, m in list(make.items())[:: 1 if i % 2 == 0 else -1]:
                start = time.perf_counter()
                r = run_episode(m(i))
                rows[task.name].append({**r, "episode_time": time.perf_counter() - start})
        episode = {k: statistics.median(r["episode_time"] for r in v) for k, v in rows.items()}
        wall = {k: statistics.median(r["wall_time"] for r in v) for k, v in rows.items()}
        sim = {k: statistics.median(r["sim_time"] for r in v) for k, v in rows.items()}
        outcomes = {k: {o: sum(r["outcome"] == o for r in v) for o in dict.fromkeys(r["outcome"] for r in v)}
                    for k, v in rows.items()}
        print(f"{robot}: median per episode pick {episode['pick']:.2f} s, place {episode['place']:.2f} s "
              f"({episode['place'] / episode['pick']:.2f}x); the attempt alone pick {wall['pick']:.2f} s, place "
              f"{wall['place']:.2f} s ({wall['place'] / wall['pick']:.2f}x); simulated pick {sim['pick']:.2f} s, place {sim['place']:.2f} s "
              f"({sim['place'] / sim['pick']:.2f}x); outcomes {outcomes}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
