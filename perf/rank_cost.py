"""What the tolerance study's rank correlation costs (not a test): Kendall's tau-b per call,
``scipy.stats.kendalltau`` against ``benchmark.study.rank.kendall_tau`` (the same value, counted
over all pairs at once), on ``--estimators`` values; and one ``rank_correlation`` of synthetic
records (estimators x objects x seeds, ``--boot`` replicates) with each tau, side by side in one
process. Ratios against scipy's.

    python perf/rank_cost.py [--estimators 12] [--objects 5] [--seeds 10] [--boot 1000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from unittest import mock

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def scipy_tau(x, y):
    from scipy.stats import kendalltau

    if len(x) < 2:
        return None
    tau = kendalltau(x, y, method="asymptotic").statistic
    return None if not np.isfinite(tau) else float(tau)


def records(n_est: int, n_obj: int, n_seeds: int, rng) -> list[dict]:
    out = []
    for e in range(n_est):
        for o in range(1, n_obj + 1):
            for s in range(n_seeds):
                err = abs(rng.normal(0.0, 0.004 * (e + 1)))
                out.append({"estimator": f"est{e:02d}", "kind": "noisy", "obj_id": o, "object": f"obj{o}", "seed": s,
                            "success": bool(err < 0.01), "add_s": err, "adds": err, "pad_err_mm": 1000 * err,
                            "diameter": 0.1})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--estimators", type=int, default=12)
    ap.add_argument("--objects", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--boot", type=int, default=1000)
    args = ap.parse_args()
    from benchmark.study import rank

    rng = np.random.default_rng(0)
    x, y = rng.random(args.estimators), np.round(rng.random(args.estimators), 1)
    calls = 2000
    t = time.perf_counter()
    for _ in range(calls):
        scipy_tau(x, y)
    per_scipy = (time.perf_counter() - t) / calls
    t = time.perf_counter()
    for _ in range(calls):
        rank.kendall_tau(x, y)
    per_ours = (time.perf_counter() - t) / calls
    print(f"tau-b of {args.estimators} values: scipy {1e6 * per_scipy:.0f} us, kendall_tau {1e6 * per_ours:.0f} us "
          f"(x{per_ours / per_scipy:.2f})")
    recs = records(args.estimators, args.objects, args.seeds, rng)
    t = time.perf_counter()
    with mock.patch.object(rank, "kendall_tau", scipy_tau):
        a = rank.rank_correlation(recs, args.boot, 0)
    with_scipy = time.perf_counter() - t
    t = time.perf_counter()
    b = rank.rank_correlation(recs, args.boot, 0)
    ours = time.perf_counter() - t
    print(f"rank_correlation ({len(recs)} records, {args.boot} replicates): scipy {with_scipy:.1f} s, "
          f"kendall_tau {ours:.1f} s (x{ours / with_scipy:.2f}); same summary: {a == b}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
