"""Overhead of a served estimator (``t6d serve`` + ``remote:tcp://``, loopback) per call against
the same estimator in process, on the benchmark's 640 x 480 rgb + float32 depth frame.

    MUJOCO_GL=egl nice -n 15 python perf/remote_overhead.py --calls 200

Serves the noisy oracle (ground truth travels with every call, as in the benchmark) in a
subprocess, and prints the median and mean time per ``estimate`` of both, their difference
(the transport: packing, two copies of ~2.1 MB over loopback, unpacking) and the ratio.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _time_calls(estimator, rgb, depth, K, gt, calls: int) -> np.ndarray:
    out = []
    estimator.reset(0)
    for _ in range(calls):
        start = time.perf_counter()
        estimator.set_ground_truth(gt)
        estimator.estimate(rgb, depth, K)
        out.append(time.perf_counter() - start)
    return np.array(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--calls", type=int, default=200)
    args = p.parse_args(argv)
    from sim.pose import Pose
    from t6d.detection import Detection
    from t6d.estimators import NoisyOracleEstimator
    from t6d.estimators.remote import RemoteEstimator

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 1.5, (480, 640)).astype(np.float32)
    K = np.array([[1066.8, 0, 312.99], [0, 1067.5, 241.31], [0, 0, 1]])
    gt = [Detection(i, 1.0, Pose(np.eye(3), np.array([0.05 * i, 0.0, 0.9])), np.array([10.0, 20, 110, 220]))
          for i in range(1, 6)]  # a target and four distractors
    server = subprocess.Popen([sys.executable, "-m", "cli.main", "serve", "--estimator", "noisy", "--port", "0",
                               "--estimator-arg", "translation_sigma_mm=10", "--estimator-arg", "rotation_sigma_deg=5"],
                              stdout=subprocess.PIPE, text=True, env=dict(os.environ, MUJOCO_GL="egl"))
    try:
        endpoint = server.stdout.readline().split()[-1]
        remote = RemoteEstimator(endpoint)
        local = NoisyOracleEstimator(10.0, 5.0)
        _time_calls(remote, rgb, depth, K, gt, 10)  # warm up both
        _time_calls(local, rgb, depth, K, gt, 10)
        t_local = _time_calls(local, rgb, depth, K, gt, args.calls)
        t_remote = _time_calls(remote, rgb, depth, K, gt, args.calls)
        remote.close()
    finally:
        server.terminate()
        server.wait()
    ms = 1000.0
    print(f"{args.calls} calls, 640x480 rgb uint8 + depth float32 (2.1 MB), 5 ground-truth detections")
    print(f"in process: median {ms * np.median(t_local):.3f} ms, mean {ms * t_local.mean():.3f} ms")
    print(f"served    : median {ms * np.median(t_remote):.3f} ms, mean {ms * t_remote.mean():.3f} ms, "
          f"p95 {ms * np.percentile(t_remote, 95):.3f} ms")
    print(f"overhead per call: {ms * (np.median(t_remote) - np.median(t_local)):.3f} ms (median), "
          f"ratio {np.median(t_remote) / np.median(t_local):.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
