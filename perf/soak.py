"""A 1,000-episode soak of ``t6d bench``: consecutive oracle episodes in one worker (this
process, exactly what a benchmark worker runs: ``benchmark.worker.run_episode``), printing the
resident memory and the open file descriptors every ``--every`` episodes, and the growth of
the resident memory over the last half (the target: < 2 %).

    MUJOCO_GL=egl T6D_MODELS_DIR=/work/shared/ycb nice -n 15 python perf/soak.py \\
        --episodes 1000 --out /work/runs/soak

Episodes go seeds outermost over every object (``benchmark.grid.build_grid``), so the first
pass meets every object once and what follows only repeats them: any growth after it is a
leak, not a cache filling. The records are appended to ``<out>/records.jsonl`` as the
benchmark writes them; ``<out>/memory.csv`` holds the measurements.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def rss_mib() -> float:
    """Resident set size of this process [MiB] (``VmRSS`` of /proc/self/status)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def main(argv=None) -> int:
    from benchmark.grid import EstimatorSpec, build_grid
    from benchmark.worker import available_objects, init_worker, run_episode

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--every", type=int, default=50, help="measure every this many episodes")
    p.add_argument("--out", default="runs/soak")
    p.add_argument("--models-dir", default=os.environ.get("T6D_MODELS_DIR"))
    p.add_argument("--depth-noise", default="kinect")
    args = p.parse_args(argv)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    obj_ids = available_objects(args.models_dir)
    init_worker(args.models_dir)
    seeds = list(range(math.ceil(args.episodes / len(obj_ids))))
    specs = build_grid([EstimatorSpec("oracle")], obj_ids, seeds, depth_noise=args.depth_noise)[: args.episodes]
    rows = [(0, rss_mib(), open_fds(), 0.0)]
    print(f"{len(specs)} oracle episodes over {len(obj_ids)} objects, one worker; pid {os.getpid()}", flush=True)
    print(f"{'episodes':>8s} {'RSS MiB':>8s} {'fds':>5s} {'wall s':>8s} outcomes", flush=True)
    start = time.perf_counter()
    outcomes: dict[str, int] = {}
    with open(out / "records.jsonl", "w", encoding="utf-8") as records, open(out / "memory.csv", "w") as mem:
        mem.write("episodes,rss_mib,open_fds,wall_s\n")
        mem.write(",".join(str(v) for v in rows[0]) + "\n")
        for i, spec in enumerate(specs, 1):
            record = run_episode(spec)
            records.write(json.dumps(record, sort_keys=True) + "\n")
            outcomes[record["outcome"]] = outcomes.get(record["outcome"], 0) + 1
            if i % args.every == 0 or i == len(specs):
                row = (i, round(rss_mib(), 1), open_fds(), round(time.perf_counter() - start, 1))
                rows.append(row)
                mem.write(",".join(str(v) for v in row) + "\n")
                mem.flush()
                records.flush()
                print(f"{row[0]:8d} {row[1]:8.1f} {row[2]:5d} {row[3]:8.0f} {outcomes}", flush=True)
    half = [r for r in rows if r[0] >= len(specs) // 2]
    if len(half) >= 2:
        a, b = half[0], half[-1]
        print(f"RSS over episodes {a[0]}..{b[0]}: {a[1]:.1f} -> {b[1]:.1f} MiB "
              f"({100 * (b[1] - a[1]) / a[1]:+.2f} %); fds {a[2]} -> {b[2]}; wall {rows[-1][3]:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
