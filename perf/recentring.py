"""How much each gripper re-centres an object it closes on off-centre (issue 51; a measurement, not a test).

    MUJOCO_GL=egl OMP_NUM_THREADS=1 python perf/recentring.py [--objects 2,3,4,5,9] [--seeds 3]
        [--offsets 0,5,10,15] [--grippers 2f85,franka_hand] [--robot 2f85]

Each episode is a single scene (the benchmark's world, real meshes, Menagerie's models) whose target
gets an estimate off its true pose by ``offset`` mm along the closing axis (x) of its reference
grasp -- the one grasp planned from the true pose (``GraspWorld.reference_grasp``), executed at the
estimate (the ``fixed`` policy) -- so the pads arrive ``offset`` mm off the object's grasp centre.
Measured in the hand's (pinch) frame along the closing axis: where the object sat when the pads
arrived (``before``) and once closed (``after``), from the attempt's own trace. The re-centred share
is ``1 - |after| / |before|`` (1: the closing put the object back between the pads, 0: it stayed
where the error put it); the residual ``|after|`` is what a placement inherits. Printed per gripper
and offset: the median before, after, the share, and the outcomes.

Measured: see docs/tasks.md (the table there is this script's output with the defaults).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def measure(world, obj_id: int, seed: int, offset: float):
    """(x before closing, x closed) [m] in the hand frame and the outcome of one offset attempt, or None
    when the object has no reference grasp in that scene."""
    import numpy as np

    from sim.pose import Pose
    from t6d.detection import Detection

    world.build(np.random.default_rng(seed), obj_id)
    ref = world.reference_grasp()
    if ref is None:
        return None
    x_axis = world.T_world_target_rest.R @ ref.T_obj_grasp.R[:, 0]
    T_est = Pose(world.T_world_target_rest.R, world.T_world_target_rest.t + offset * x_axis)
    seen = []
    execute = world._execute

    def traced(*a, **k):
        trace, placed = execute(*a, **k)
        seen.append(trace)
        return trace, placed

    world._execute = traced
    try:
        result = world.attempt([Detection(obj_id, 1.0, world.scene.T_world_cam.inverse() @ T_est)],
                               frame=world.render(images=False), truth_scene=True)
    finally:
        world._execute = execute
    trace = seen[-1]
    if trace.T_hand_obj_approach is None or trace.T_hand_obj_closed is None:
        return None, None, result.outcome.value
    # the object's grasp centre in the hand frame: the reference grasp's origin on the object
    c = ref.T_obj_grasp.t
    before = (trace.T_hand_obj_approach.R @ c + trace.T_hand_obj_approach.t)[0]
    after = (trace.T_hand_obj_closed.R @ c + trace.T_hand_obj_closed.t)[0]
    return float(before), float(after), result.outcome.value


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", default="2,3,4,5,9", help="BOP ycbv ids")
    ap.add_argument("--seeds", type=int, default=3, help="scenes per object (seeds 0..N-1)")
    ap.add_argument("--offsets", default="0,5,10,15", help="offsets along the closing axis [mm]")
    ap.add_argument("--grippers", default="2f85,franka_hand", help="--gripper models")
    ap.add_argument("--robot", default="2f85", help="2f85 (the floating mount) or panda")
    args = ap.parse_args()
    from collections import Counter

    from envs.world import GraspWorld
    from envs.world_config import TaskConfig, WorldConfig
    from sim.objects import ObjectLibrary

    library = ObjectLibrary.from_env()
    ids = [int(v) for v in args.objects.split(",")]
    offsets = [float(v) for v in args.offsets.split(",")]
    print(f"{'gripper':12} {'offset mm':>9} {'before mm':>9} {'after mm':>8} {'re-centred':>10}  outcomes")
    for gripper in args.grippers.split(","):
        world = GraspWorld(library, WorldConfig(gripper_model=gripper, robot=args.robot, gripper="menagerie",
                                                task=TaskConfig(grasp_policy="fixed")))
        for off in offsets:
            before, after, outcomes = [], [], Counter()
            for obj_id in ids:
                for seed in range(args.seeds):
                    got = measure(world, obj_id, seed, off / 1000.0)
                    if got is None:
                        continue
                    b, a, outcome = got
                    outcomes[outcome] += 1
                    if b is not None:
                        before.append(abs(b) * 1000), after.append(abs(a) * 1000)
            share = (1 - statistics.median(after) / statistics.median(before)) if before and off > 0 else float("nan")
            print(f"{gripper:12} {off:9.0f} {statistics.median(before):9.1f} {statistics.median(after):8.1f} "
                  f"{share:10.2f}  {dict(outcomes)}", flush=True)
        world.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
