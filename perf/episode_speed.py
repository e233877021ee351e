"""Where one oracle benchmark episode's time goes, today's path against the lean one
(``envs.world.WorldConfig.lean``), side by side in one process (not a test).

    MUJOCO_GL=egl python perf/episode_speed.py [--objects all] [--seeds 2] [--gripper auto] [--profile]

For every (object, seed) the very same episode (``benchmark.worker.run_episode``, oracle, the
``kinect`` depth noise) runs on both paths, interleaved and in alternating order, so a busy
machine slows both alike. Printed: seconds per episode of each stage on each path (explicit
timers around the functions below; a stage's time excludes the stages it calls), the
per-episode time of each path and their ratio; and every record, timing fields aside
(``benchmark.grid.TIMING_FIELDS``), is compared between the paths -- any difference is
printed and the script exits 1. The per-object preparation (grasp set, stable poses) is
computed once before timing and shared by both paths' worlds (it is the same LRU entry either
way; a benchmark worker computes it once per object). Objects from ``$T6D_MODELS_DIR``
(stand-ins when unset); ``--gripper`` as ``t6d bench --gripper`` (``auto``: Menagerie's 2F-85
when ``$MENAGERIE_ROOT`` has it). ``--profile``: also the top functions of a cProfile of each
path. Shared CPUs make absolute numbers noisy; the ratio within one run is the point.
"scene build" counts ``GraspWorld.build`` outside the other stages, closing the previous
scene's renderer (today's path: its OpenGL context) included.

Measured (21 YCB-Video objects x 2 seeds, 2 shared cores, load average ~2.9, mujoco 4.0.1):
Menagerie's 2F-85 0.849 -> 0.288 s/episode (2.95x), the built-in gripper 0.690 -> 0.221
(3.13x); rendering 0.40 -> 0.027 s, interpolation 0.076 -> 0.005 s, renderer setup 0.13 ->
0.064 s per episode; all 42 records identical.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from envs.robots.gripper import GRIPPER_CHOICES  # noqa: E402  (after the path above)

PATHS = ("baseline", "lean")


def stage_functions():
    """{stage: [(owner, attribute)]}: the functions timed for each stage."""
    import envs.task_env as task_env
    import envs.world as world
    from envs.grasp_execution import GraspExecutor
    from sim.render import SceneRenderer
    from sim.scene import Scene

    return {
        "scene build": [(world.GraspWorld, "build")],
        "settling": [(Scene, "settle")],
        "grasp-set lookup": [(world.GraspWorld, "prep")],
        "planning": [(world.GraspWorld, "plan")],
        "interpolation": [(GraspExecutor, "_target")],
        "physics of the attempt": [(GraspExecutor, "run")],
        "renderer setup": [(SceneRenderer, "__init__")],
        "rendering": [(SceneRenderer, name) for name in ("render", "render_rgb", "render_depth", "render_instances",
                                                          "render_full_masks")]
                     + [(world.GraspWorld, "noisy_depth")],
        "estimation": [(task_env.YCBGraspTaskEnv, "_estimate"), (world.GraspWorld, "ground_truth")],
    }


class StageTimer:
    """Wraps the stage functions; ``acc[stage]`` adds up exclusive wall time [s] (a call's time
    minus that of the timed calls inside it)."""

    def __init__(self) -> None:
        self.acc: dict[str, float] = defaultdict(float)
        self._stack: list[float] = []
        for stage, targets in stage_functions().items():
            for owner, name in targets:
                setattr(owner, name, self._wrap(getattr(owner, name), stage))

    def _wrap(self, f, stage):
        stack, acc = self._stack, self.acc

        @functools.wraps(f)
        def timed(*args, **kwargs):
            stack.append(0.0)
            start = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                acc[stage] += elapsed - stack.pop()
                if stack:
                    stack[-1] += elapsed
        return timed

    def take(self) -> dict[str, float]:
        out = dict(self.acc)
        self.acc.clear()
        return out


def main(argv=None) -> int:
    import cProfile
    import pstats

    from benchmark import worker as benchmark
    from benchmark.grid import TIMING_FIELDS, EpisodeSpec, EstimatorSpec
    from envs.robots.gripper import resolve_gripper

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--objects", default="all", help="'all' or ids/names, comma-separated")
    p.add_argument("--seeds", type=int, default=2, help="seeds 0 .. N-1 per object")
    p.add_argument("--gripper", default="auto", choices=GRIPPER_CHOICES)
    p.add_argument("--depth-noise", default="kinect")
    p.add_argument("--profile", action="store_true", help="print a cProfile of each path too")
    args = p.parse_args(argv)

    found = resolve_gripper(args.gripper)
    benchmark.init_worker(os.environ.get("T6D_MODELS_DIR"), gripper=found.kind)
    library = benchmark.library()
    obj_ids = library.select(args.objects)
    specs = [EpisodeSpec(EstimatorSpec("oracle"), int(o), s, args.depth_noise) for o in obj_ids
             for s in range(args.seeds)]

    def use(path: str):
        benchmark._WORKER["lean"] = path == "lean"
        return benchmark.task_env(args.depth_noise).unwrapped

    worlds = {path: use(path).world for path in PATHS}
    for w in worlds.values():  # room for every object: none is recomputed while timing
        w.config = dataclasses.replace(w.config, prep_cache_size=max(w.config.prep_cache_size, len(obj_ids)))
    worlds["lean"]._prep = worlds["baseline"]._prep  # one LRU: the same entries either way
    start = time.perf_counter()
    for o in obj_ids:
        worlds["baseline"].prep(o)
    prep_time = time.perf_counter() - start
    # One untimed episode per path: imports, first contexts, caches outside the worlds.
    for path in PATHS:
        use(path)
        benchmark.run_episode(specs[0])

    timer = StageTimer()
    stages: dict[str, dict[str, float]] = {path: defaultdict(float) for path in PATHS}
    totals = dict.fromkeys(PATHS, 0.0)
    profiles = {path: cProfile.Profile() for path in PATHS} if args.profile else {}
    records: dict[str, list[dict]] = {path: [] for path in PATHS}
    for i, spec in enumerate(specs):
        for path in (PATHS if i % 2 == 0 else PATHS[::-1]):
            use(path)
            timer.take()
            if profiles:
                profiles[path].enable()
            t0 = time.perf_counter()
            rec = benchmark.run_episode(spec)
            elapsed = time.perf_counter() - t0
            if profiles:
                profiles[path].disable()
            totals[path] += elapsed
            for stage, sec in timer.take().items():
                stages[path][stage] += sec
            records[path].append(rec)
    n = len(specs)

    # "other" = episode time minus the timed stages, per path.
    for path in PATHS:
        timed = sum(v for k, v in stages[path].items() if not k.startswith("other"))
        stages[path]["other (env, scoring, harness)"] = totals[path] - timed

    def strip(r: dict) -> dict:
        return {k: v for k, v in r.items() if k not in TIMING_FIELDS}

    diffs = [(a["key"], k, a[k], b.get(k)) for a, b in zip(records["baseline"], records["lean"])
             for k in strip(a) if strip(a)[k] != strip(b).get(k)]
    outcomes = defaultdict(int)
    for r in records["lean"]:
        outcomes[r["outcome"]] += 1

    load = os.getloadavg()
    print(f"{n} oracle episodes ({len(obj_ids)} objects x {args.seeds} seeds), gripper {found.label}, "
          f"depth noise {args.depth_noise}; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"per-object preparation (once, shared, untimed below): {prep_time:.1f} s")
    print(f"{'stage [s per episode]':32s} {'baseline':>9s} {'lean':>9s} {'ratio':>7s}")
    names = list(stage_functions()) + ["other (env, scoring, harness)"]
    for stage in names:
        b, f = stages["baseline"].get(stage, 0.0) / n, stages["lean"].get(stage, 0.0) / n
        ratio = f"{b / f:7.2f}" if f > 1e-6 else "      -"
        print(f"{stage:32s} {b:9.4f} {f:9.4f} {ratio}")
    b, f = totals["baseline"] / n, totals["lean"] / n
    print(f"{'episode':32s} {b:9.4f} {f:9.4f} {b / f:7.2f}")
    print(f"baseline {b:.3f} s/episode, lean {f:.3f} s/episode: {b / f:.2f}x faster")
    print("outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())))
    if profiles:
        for path in PATHS:
            print(f"\n--- cProfile, {path} path (own time) ---")
            pstats.Stats(profiles[path]).sort_stats("tottime").print_stats(15)
    if diffs:
        print(f"RECORDS DIFFER in {len({d[0] for d in diffs})} of {n} episodes:")
        for key, field, a, b in diffs[:20]:
            print(f"  {key} {field}: baseline {a!r} lean {b!r}")
        return 1
    print(f"records identical (all fields but {', '.join(TIMING_FIELDS)}) in all {n} episodes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
