"""Do two benchmark output folders hold the same episodes? Compares ``records.jsonl`` record by
record (matched by ``key``) on every field but the timing fields (``benchmark.grid.TIMING_FIELDS``),
``summary.json`` on every value not named for a time nor made of times (``TIMING_DERIVED``; floats to
1e-9 relative), and every other
file byte for byte except
``report.md`` and the plots (which show timings); exits 1 on any difference, printing the first few.

    python scripts/compare_runs.py runs/before runs/after

Each argument is a ``t6d bench`` folder or a folder of them (compared by their relative paths);
a folder without records (``t6d bench export``, ``t6d generate``) is compared file by file, its
PNG images included.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
from pathlib import Path

from benchmark.grid import TIMING_FIELDS
from benchmark.record import read_record

RECORDS = "records.jsonl"
SUMMARY = "summary.json"
# Outputs that show timings or are drawn from them: not part of the equality.
SKIPPED = {"report.md", "report.html", SUMMARY}  # the reports show wall times (the summary: compared without)


def _records(path: Path) -> dict[str, dict]:
    """The records by key, each read as the current schema (``benchmark.record.read_record``: an
    older folder's records get their schema's declared defaults), timings left out."""
    out = {}
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.strip():
                r = read_record(json.loads(line))
                out[r["key"]] = {k: v for k, v in r.items() if k not in TIMING_FIELDS}
    return out


# Summary entries made of timings whose names do not say so (the share of wall time spent rendering).
TIMING_DERIVED = {"render_share"}


def _without_times(value):
    """``value`` (a parsed summary) without the entries whose key names a time or is made of times."""
    if isinstance(value, dict):
        return {k: _without_times(v) for k, v in value.items() if "time" not in str(k) and k not in TIMING_DERIVED}
    if isinstance(value, list):
        return [_without_times(v) for v in value]
    return value


def _same_summary(a, b, path: str = "") -> list[str]:
    """Where two summaries differ: equal, floats to 1e-9 relative (a report written before the
    records were sorted by key summed its fits in the order workers finished: ~1e-11 apart)."""
    if isinstance(a, float) and isinstance(b, float):
        return [] if math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) else [f"{path}: {a!r} vs {b!r}"]
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}/{k}: only in one" for k in sorted(set(a) ^ set(b))]
        return out + [d for k in sorted(set(a) & set(b)) for d in _same_summary(a[k], b[k], f"{path}/{k}")]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (u, v) in enumerate(zip(a, b)) for d in _same_summary(u, v, f"{path}[{i}]")]
    return [] if a == b else [f"{path}: {a!r} vs {b!r}"]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def compare(a: Path, b: Path) -> list[str]:
    """The differences between folders ``a`` and ``b`` (empty when they hold the same episodes)."""
    problems = []
    files_a = {p.relative_to(a) for p in a.rglob("*") if p.is_file()}
    files_b = {p.relative_to(b) for p in b.rglob("*") if p.is_file()}
    def shows_timings(rel: Path) -> bool:
        """The report, the summary, plots and logs of a bench folder (one holding records.jsonl);
        every file of another folder (a ``t6d bench export`` or ``t6d generate`` dataset: its
        PNGs are images) counts."""
        in_bench = (a / rel.parent / RECORDS).is_file() or (b / rel.parent / RECORDS).is_file()
        return rel.suffix == ".log" or (in_bench and (rel.name in SKIPPED or rel.suffix == ".png"))

    for rel in sorted(files_a ^ files_b):
        if not shows_timings(rel):
            problems.append(f"{rel}: only in {a if rel in files_a else b}")
    for rel in sorted(files_a & files_b):
        if rel.name == RECORDS:
            ra, rb = _records(a / rel), _records(b / rel)
            for key in sorted(set(ra) ^ set(rb)):
                problems.append(f"{rel}: episode {key!r} only in {a if key in ra else b}")
            for key in sorted(set(ra) & set(rb)):
                fields = sorted(f for f in set(ra[key]) | set(rb[key]) if ra[key].get(f) != rb[key].get(f))
                if fields:
                    problems.append(f"{rel}: {key!r} differs in {fields}: "
                                    + "; ".join(f"{f} {ra[key].get(f)!r} vs {rb[key].get(f)!r}" for f in fields[:3]))
        elif rel.name == SUMMARY:
            sa, sb = (_without_times(json.loads((d / rel).read_text())) for d in (a, b))
            problems += [f"{rel}{d}" for d in _same_summary(sa, sb)]
        elif not shows_timings(rel) and _digest(a / rel) != _digest(b / rel):
            problems.append(f"{rel}: the bytes differ")
    return problems


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    parser.add_argument("--show", type=int, default=20, help="differences printed at most")
    args = parser.parse_args(argv)
    for folder in (args.a, args.b):
        if not folder.is_dir():
            print(f"compare_runs: {folder} is not a folder", file=sys.stderr)
            return 2
    problems = compare(args.a, args.b)
    n_records = sum(len(_records(p)) for p in args.a.rglob(RECORDS))
    for line in problems[: args.show]:
        print(line)
    if problems:
        print(f"{len(problems)} differences ({n_records} records in {args.a})")
        return 1
    print(f"the same: {n_records} records (all fields but {', '.join(TIMING_FIELDS)}) and every other file")
    return 0


if __name__ == "__main__":
    sys.exit(main())
