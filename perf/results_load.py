"""How long reading a results folder's records into a table takes (not a test): plain dicts
(``benchmark.runner.read_records``), the pandas table (``benchmark.results.load``) and, when
installed, polars reading the same JSON lines; ratios against the plain read.

    python perf/results_load.py [--records 100000]

The records are copies of one real-looking record (``EpisodeRecord.from_attempt`` of a single-scene
episode) with distinct keys and seeds, written to a temporary folder.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def one_record() -> dict:
    from benchmark.grid import EpisodeSpec, EstimatorSpec
    from benchmark.scenarios.single import SingleObject
    from t6d.metrics import PoseErrors
    from tests.bench_fakes import synthetic_record

    spec = EpisodeSpec(EstimatorSpec("noisy", 10.0, 5.0), SingleObject(4), 0)
    return synthetic_record(spec, "success", PoseErrors(0.01, 0.005, 3.0, 0.004), n_feasible_grasps=40,
                            wall_time=0.3).to_dict()


def timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", type=int, default=100_000)
    args = ap.parse_args()
    from benchmark.results import load
    from benchmark.runner import RECORDS, read_records

    base = one_record()
    with tempfile.TemporaryDirectory() as tmp:
        with open(Path(tmp) / RECORDS, "w") as f:
            for i in range(args.records):
                f.write(json.dumps({**base, "key": f"{base['key']}#{i}", "seed": i}) + "\n")
        plain = timed(lambda: read_records(tmp))
        rows = [("plain dicts (read_records)", plain), ("pandas (benchmark.results.load)", timed(lambda: load(tmp)))]
        try:
            import polars

            rows.append(("polars.read_ndjson", timed(lambda: polars.read_ndjson(Path(tmp) / RECORDS))))
        except ImportError:
            rows.append(("polars (not installed)", float("nan")))
    print(f"{args.records} records")
    for name, seconds in rows:
        print(f"  {name:34s} {seconds:7.3f} s  x{seconds / plain:5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
