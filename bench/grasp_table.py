"""The oracle grasp table: per YCB-Video object, the share of seeded single-object episodes of
``t6d/YCBGraspTask-v0`` whose scripted grasp lifted it, and the outcome counts; optionally the
same over growing injected pose noise (the noise trend).

    MUJOCO_GL=egl python bench/grasp_table.py --seeds 20                 # the 21 x 20 oracle table
    MUJOCO_GL=egl python bench/grasp_table.py --seeds 10 --noise 0,0 5,2 10,5 20,10 40,20 \\
        --objects 005_tomato_soup_can 006_mustard_bottle 011_banana      # trend: (mm, deg) levels
    MUJOCO_GL=egl python bench/grasp_table.py --seeds 10 --gripper builtin # the built-in gripper

Prints a Markdown table and writes JSON lines (one per episode) to ``--out`` if given. The
baseline beside it is the Acceptance bar: >= 90 % per object with the oracle.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _episodes(args):
    # Seed-major: parallel workers start on different objects (each grasp set is computed once).
    return [(name, seed, lvl) for lvl in args.noise for seed in range(args.seeds) for name in args.objects]


_ENV = {}
_GRIPPER = {"choice": "auto"}  # set by main(); spawned workers get it through _init


def _init(gripper: str) -> None:
    _GRIPPER["choice"] = gripper


def _run(job):
    import gymnasium as gym

    import envs  # noqa: F401
    from sim.objects import ObjectLibrary
    from t6d.estimators import NoisyOracleEstimator, OracleEstimator

    name, seed, (t_mm, r_deg) = job
    if "env" not in _ENV:
        lib = ObjectLibrary.from_env()
        _ENV["lib"] = lib
        from envs.world import WorldConfig

        _ENV["env"] = gym.make("t6d/YCBGraspTask-v0", library=lib, estimator="oracle",
                               config=WorldConfig(gripper=_GRIPPER["choice"]))
        _ENV["gripper"] = _ENV["env"].unwrapped.world.gripper.label
    env, lib = _ENV["env"], _ENV["lib"]
    env.unwrapped.estimator = OracleEstimator() if t_mm == 0 and r_deg == 0 else NoisyOracleEstimator(t_mm, r_deg)
    t0 = time.perf_counter()
    env.reset(seed=seed, options={"target_obj_id": lib.by_name(name).obj_id})
    _, reward, _, _, info = env.step(0)
    e = info.get("errors") or {}
    return {"object": name, "seed": seed, "trans_sigma_mm": t_mm, "rot_sigma_deg": r_deg,
            "outcome": info["outcome"], "success": bool(reward), "detail": info.get("detail", ""),
            "admits_grasp": info.get("placement_admits_grasp"), "add": e.get("add"),
            "trans_err_mm": None if e.get("translation_error") is None else 1e3 * e["translation_error"],
            "rot_err_deg": e.get("rotation_error_deg"), "wall": time.perf_counter() - t0,
            "sim_time": info.get("sim_time"), "gripper": _ENV["gripper"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--objects", nargs="*", default=None, help="object names (default: all in the library)")
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--noise", nargs="*", default=["0,0"], help="levels 'trans_mm,rot_deg'")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", type=Path, default=None, help="JSONL file for the episode records")
    p.add_argument("--gripper", choices=["auto", "menagerie", "builtin"], default="auto",
                   help="Menagerie's 2F-85 (auto: when found) or the built-in parallel jaw")
    args = p.parse_args(argv)
    args.noise = [tuple(float(v) for v in lvl.split(",")) for lvl in args.noise]
    if args.objects is None:
        from sim.objects import ObjectLibrary

        args.objects = ObjectLibrary.from_env().names
    jobs = _episodes(args)
    t0 = time.perf_counter()
    if args.workers > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(args.workers, initializer=_init, initargs=(args.gripper,)) as pool:
            records = list(pool.imap(_run, jobs))
    else:
        _init(args.gripper)
        records = [_run(j) for j in jobs]
    wall = time.perf_counter() - t0
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with open(args.out, "w") as f:
            for r in records:
                f.write(json.dumps(r) + "\n")
    by = collections.defaultdict(list)
    for r in records:
        by[(r["trans_sigma_mm"], r["rot_sigma_deg"], r["object"])].append(r)
    print(f"\ngripper: {records[0]['gripper'] if records else '-'}")
    print(f"{len(records)} episodes in {wall:.0f} s wall ({wall / max(len(records), 1):.2f} s/episode)\n")
    for lvl in args.noise:
        print(f"### noise: translation sigma {lvl[0]:g} mm, rotation sigma {lvl[1]:g} deg\n")
        print("| object | success | rate | outcomes | grasp admitted |")
        print("|---|---|---|---|---|")
        tot = ok = 0
        for name in args.objects:
            rs = by[(lvl[0], lvl[1], name)]
            s = sum(r["success"] for r in rs)
            tot, ok = tot + len(rs), ok + s
            outs = ", ".join(f"{k} {v}" for k, v in collections.Counter(r["outcome"] for r in rs).most_common())
            flag = "" if s >= 0.9 * len(rs) else " **<90%**"
            print(f"| {name} | {s}/{len(rs)} | {s / max(len(rs), 1):.0%}{flag} | {outs} | "
                  f"{'yes' if rs and rs[0]['admits_grasp'] else 'no'} |")
        print(f"| **all** | {ok}/{tot} | {ok / max(tot, 1):.0%} | | |\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
