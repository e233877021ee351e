"""Where one oracle benchmark episode's time goes, this tree against a git ref (not a test).

    MUJOCO_GL=egl python perf/episode_speed.py [--ref HEAD] [--objects all] [--seeds 2] [--gripper auto] [--profile]

The very same episodes (``benchmark.worker.run_episode``, oracle, the ``kinect`` depth noise)
run in a child process per tree: this working tree, and ``--ref`` checked out as a temporary git
worktree (default ``HEAD``: the last commit, so an uncommitted change is measured against what
it changes). The children run in the order ref, tree, tree, ref, so a busy machine slows both
alike; each warms up on one untimed episode and computes the per-object preparation (grasp set,
stable poses) before timing. Printed: seconds per episode of each stage on each tree (explicit
timers around the functions below; a stage's time excludes the stages it calls; a function a
tree lacks is not timed there), the per-episode time of each and their ratio; and every record,
timing fields aside (``benchmark.grid.TIMING_FIELDS``), is compared between the trees -- any
difference is printed and the script exits 1. Objects from ``$T6D_MODELS_DIR`` (stand-ins when
unset); ``--gripper`` as ``t6d bench --gripper``. ``--profile``: the top functions of a
cProfile of each tree's run. Shared CPUs make absolute numbers noisy; the ratio is the point.

Measured before this script compared trees (issue 25's in-process comparison of the path
before ``WorldConfig.lean`` and the lean one; 21 YCB-Video objects x 2 seeds, 2 shared cores,
mujoco 4.0.1): Menagerie's 2F-85 0.849 -> 0.288 s/episode (2.95x), the built-in gripper 0.690
-> 0.221 (3.13x); all 42 records identical. The lean path has since become the only one.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
TREES = ("ref", "tree")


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
                if hasattr(owner, name):  # a tree without the function: not timed there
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


def child(args) -> None:
    """Time the episodes in this process (the packages of the tree on its path); one JSON line."""
    import cProfile
    import io
    import pstats

    from benchmark import worker as benchmark
    from benchmark.grid import EstimatorSpec, build_grid
    from envs.robots.gripper import resolve_gripper

    found = resolve_gripper(args.gripper)
    benchmark.init_worker(os.environ.get("T6D_MODELS_DIR"), gripper=found.kind)
    obj_ids = benchmark.library().select(args.objects)
    # build_grid: the one call both trees' grids answer alike, whatever their spec's fields
    specs = build_grid([EstimatorSpec("oracle")], [int(o) for o in obj_ids], list(range(args.seeds)), args.depth_noise)
    world = benchmark.task_env(args.depth_noise).unwrapped.world
    world.config = dataclasses.replace(world.config, prep_cache_size=max(world.config.prep_cache_size, len(obj_ids)))
    for o in obj_ids:  # the per-object preparation, untimed: a benchmark worker makes it once per object
        world.prep(o)
    benchmark.run_episode(specs[0])  # imports, the first contexts, caches outside the world
    timer = StageTimer()
    profile = cProfile.Profile() if args.profile else None
    stages: dict[str, float] = defaultdict(float)
    records, total = [], 0.0
    for spec in specs:
        timer.take()
        if profile:
            profile.enable()
        start = time.perf_counter()
        records.append(benchmark.run_episode(spec))
        total += time.perf_counter() - start
        if profile:
            profile.disable()
        for stage, sec in timer.take().items():
            stages[stage] += sec
    text = ""
    if profile:
        out = io.StringIO()
        pstats.Stats(profile, stream=out).sort_stats("tottime").print_stats(15)
        text = out.getvalue()
    print(json.dumps({"stages": stages, "total": total, "records": records, "gripper": found.label,
                      "objects": len(obj_ids), "profile": text}))


def run_child(tree: Path, argv: list[str]) -> dict:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", *argv], cwd=tree, env=env,
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"episode_speed: the run in {tree} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def parse(argv):
    from envs.robots.gripper import GRIPPER_CHOICES

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--objects", default="all", help="'all' or ids/names, comma-separated")
    p.add_argument("--seeds", type=int, default=2, help="seeds 0 .. N-1 per object")
    p.add_argument("--gripper", default="auto", choices=GRIPPER_CHOICES)
    p.add_argument("--depth-noise", default="kinect")
    p.add_argument("--profile", action="store_true", help="print a cProfile of each tree's run too")
    p.add_argument("--ref", default="HEAD", help="the git ref to compare this tree against (default HEAD)")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    return p.parse_args(argv)


def main(argv=None) -> int:
    from benchmark.grid import TIMING_FIELDS

    args = parse(argv)
    if args.child:
        child(args)
        return 0
    child_argv = ["--objects", args.objects, "--seeds", str(args.seeds), "--gripper", args.gripper,
                  "--depth-noise", args.depth_noise] + (["--profile"] if args.profile else [])
    here = Path(__file__).resolve().parents[1]
    runs: dict[str, list[dict]] = {t: [] for t in TREES}
    with tempfile.TemporaryDirectory(prefix="episode-speed-") as tmp:
        ref_tree = Path(tmp) / "ref"
        subprocess.run(["git", "-C", str(here), "worktree", "add", "--detach", str(ref_tree), args.ref], check=True,
                       stdout=subprocess.DEVNULL)
        try:
            for name in ("ref", "tree", "tree", "ref"):  # a busy machine slows both alike
                runs[name].append(run_child(ref_tree if name == "ref" else here, child_argv))
        finally:
            subprocess.run(["git", "-C", str(here), "worktree", "remove", "--force", str(ref_tree)], check=False)
    stages: dict[str, dict[str, float]] = {t: defaultdict(float) for t in TREES}
    totals = dict.fromkeys(TREES, 0.0)
    for t in TREES:
        for run in runs[t]:
            totals[t] += run["total"]
            for stage, sec in run["stages"].items():
                stages[t][stage] += sec
        timed = sum(stages[t].values())
        stages[t]["other (env, scoring, harness)"] = totals[t] - timed
    n = 2 * len(runs["tree"][0]["records"])  # episodes per tree, each run twice

    def strip(r: dict) -> dict:
        return {k: v for k, v in r.items() if k not in TIMING_FIELDS}

    pairs = [(a, b) for t in TREES for a, b in zip(runs["ref"][0]["records"], runs[t][-1]["records"])]
    diffs = [(a["key"], k, a[k], b.get(k)) for a, b in pairs for k in strip(a) if strip(a)[k] != strip(b).get(k)]
    outcomes: dict[str, int] = defaultdict(int)
    for r in runs["tree"][0]["records"]:
        outcomes[r["outcome"]] += 1
    load = os.getloadavg()
    print(f"{n // 2} oracle episodes ({runs['tree'][0]['objects']} objects x {args.seeds} seeds), twice per tree; "
          f"gripper {runs['tree'][0]['gripper']}, depth noise {args.depth_noise}; ref {args.ref}; load average "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"{'stage [s per episode]':32s} {'ref':>9s} {'tree':>9s} {'ratio':>7s}")
    for stage in list(stage_functions()) + ["other (env, scoring, harness)"]:
        b, f = stages["ref"].get(stage, 0.0) / n, stages["tree"].get(stage, 0.0) / n
        ratio = f"{b / f:7.2f}" if f > 1e-6 else "      -"
        print(f"{stage:32s} {b:9.4f} {f:9.4f} {ratio}")
    b, f = totals["ref"] / n, totals["tree"] / n
    print(f"{'episode':32s} {b:9.4f} {f:9.4f} {b / f:7.2f}")
    print(f"ref {b:.3f} s/episode, tree {f:.3f} s/episode: ratio {b / f:.2f}")
    print("outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())))
    for t in TREES:
        if runs[t][0]["profile"]:
            print(f"\n--- cProfile, {t} (own time) ---\n" + runs[t][0]["profile"])
    if diffs:
        print(f"RECORDS DIFFER in {len({d[0] for d in diffs})} episodes:")
        for key, field, a, b in diffs[:20]:
            print(f"  {key} {field}: ref {a!r} tree {b!r}")
        return 1
    print(f"records identical (all fields but {', '.join(TIMING_FIELDS)}) in all {n // 2} episodes, on both runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
