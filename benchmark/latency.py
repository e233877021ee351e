"""The estimators' latency in sim time (``t6d bench --latency measured``, the default): the median
wall time of a few ``estimate`` calls on the first image of the grid's first episode, measured
once per estimator at the start of a run, in this process and before the workers start (so
nothing else runs on the cores), and written to ``summary.json`` under ``"latency"``. A resumed
run reads it back, so its episodes (whose keys carry the latency) stay the ones already run and
deterministic. ``--latency-ms L`` gives every estimator the latency L instead.

``summary.json``'s ``"latency"``: ``{label: {"ms": median [ms] rounded to 0.1 ms, "times_ms": [...],
"calls": n}}``.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmark.grid import EpisodeSpec

SUMMARY = "summary.json"
CALIBRATION_CALLS = 5


def stored_latencies(out: str | Path) -> dict[str, dict]:
    """The calibration ``summary.json`` in ``out`` holds ({} when none)."""
    path = Path(out) / SUMMARY
    if not path.is_file():
        return {}
    try:
        return dict(json.loads(path.read_text()).get("latency") or {})
    except (json.JSONDecodeError, AttributeError):
        return {}


def store_latencies(out: str | Path, latency: dict[str, dict]) -> None:
    """Merge ``latency`` into ``out/summary.json`` (written whole, through a temporary file)."""
    path = Path(out) / SUMMARY
    data = {}
    if path.is_file():
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError:
            data = {}
    data["latency"] = {**(data.get("latency") or {}), **latency}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=False))
    tmp.replace(path)


def resolve_latencies(specs: list[EpisodeSpec], out: str | Path, fixed_ms: float | None = None,
                      measure=None, calls: int = CALIBRATION_CALLS) -> tuple[list[EpisodeSpec], dict[str, float]]:
    """``specs`` with ``latency_ms`` set where it matters (``EpisodeSpec.uses_latency``): ``fixed_ms``,
    or each estimator's measured latency -- read from ``out/summary.json``, else measured now with
    ``measure(spec, calls) -> [seconds]`` (default ``benchmark.worker.measure_latency``) on its
    first episode and stored. Returns the specs and {label: ms} of the estimators concerned."""
    concerned: dict[str, EpisodeSpec] = {}
    for s in specs:
        if s.uses_latency:
            concerned.setdefault(s.estimator.label, s)
    if fixed_ms is not None:
        lat = {label: float(fixed_ms) for label in concerned}
    else:
        stored = stored_latencies(out)
        new = {}
        for label, spec in concerned.items():
            if label in stored:
                continue
            if measure is None:
                from benchmark.worker import measure_latency as measure
            times = measure(spec, calls)
            new[label] = {"ms": round(1000 * float(np.median(times)), 1), "times_ms": [round(1000 * t, 3) for t in times],
                          "calls": len(times)}
        if new:
            Path(out).mkdir(parents=True, exist_ok=True)
            store_latencies(out, new)
        stored = {**stored, **new}
        lat = {label: float(stored[label]["ms"]) for label in concerned}
    return [replace(s, latency_ms=lat[s.estimator.label]) if s.uses_latency else s for s in specs], lat
