"""Per object and noise family, the largest error a grasp tolerates, with its seed-bootstrap interval.

**Tolerance** (:func:`tolerance_table`), per object and noise family. Only records whose
``refine`` is "" (raw poses; a refined noisy pose is another estimator) enter, with
``noise_family`` set and ``kind`` not "oracle"; a record with a family but no level ("iso":
two sigmas, no single magnitude) is left out of the tolerance (it still enters the logistic
fit). The object's oracle records (``kind`` "oracle") are level 0 of every family and give
the oracle success rate ``p0`` (95 % Wilson interval reported; its uncertainty is not propagated
into the threshold). Threshold ``0.9 * p0``. Tolerance = the largest level ``L`` such that every
level ``0 < l <= L`` has a success rate ``>= 0.9 * p0`` ("stays": a level that fails ends the
tolerance even if a larger level passes again); level 0, the reference, passes by definition.
Its interval ``[tolerance_lo, tolerance_hi]``: the 2.5 and 97.5 percentiles of the same rule
over :data:`TOLERANCE_BOOT` bootstrap replicates of the object's seeds, drawn with replacement
and applied alike to the oracle and every level (a seed is the same scene for all of them), so
the threshold's own uncertainty is carried too. (Not the rule on each level's Wilson bounds: at
the preset's 17 seeds even 17 / 17 has a Wilson lower bound of 0.82 < 0.9, so that pessimistic
end could never pass a level.) Each of the three is ``{"value", "status",
"next_level"}``: ``status`` "within_levels" (the true tolerance is in ``[value, next_level)``,
``next_level`` the first failing level), "below_first_level" (the first non-zero level already
fails: ``value`` 0, i.e. below ``next_level``) or "at_least_largest_level" (no level fails:
``value`` is the largest level, a lower bound). A family entry's ``status`` is "ok", or
"not_graspable" (``p0 == 0``: no tolerance), "no_oracle" (no oracle records for the object) or
"no_levels" (no level above 0); then the three are None.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from benchmark.stats import bootstrap_counts
from benchmark.study.records import FRACTION, family_of, family_unit, level_of, noise_records, objects_of, success_rate

TOLERANCE_BOOT = 1000  # bootstrap replicates of the tolerance's interval


def tolerance_from_rates(levels, values, threshold: float) -> dict:
    """The "stays" rule: the largest level ``L`` with ``values[l] >= threshold`` for every level
    ``l <= L``; ``levels`` > 0, ascending, level 0 (the reference) passes by definition.

    Returns ``{"value", "status", "next_level"}`` (see the module docstring)."""
    value = 0.0
    for level, v in zip(levels, values):
        if v < threshold:
            status = "below_first_level" if value == 0.0 else "within_levels"
            return {"value": value, "status": status, "next_level": float(level)}
        value = float(level)
    return {"value": value, "status": "at_least_largest_level", "next_level": None}


def bootstrap_tolerance(oracle: list[dict], levels: dict[float, list[dict]], n_boot: int = TOLERANCE_BOOT,
                        seed: int = 0) -> tuple[dict, dict]:
    """The tolerance's 95 % interval ends: the rule (:func:`tolerance_from_rates`) on bootstrap
    replicates of the seeds, each replicate's multiplicities applied to the oracle's records and
    to every level's (a seed is one scene for all of them); a level lacking a drawn seed uses
    the seeds it has. Returns the replicates' results at the 2.5 and 97.5 percentiles."""
    seeds = sorted({r["seed"] for r in oracle} | {r["seed"] for rs in levels.values() for r in rs})
    index = {sd: i for i, sd in enumerate(seeds)}
    positive = sorted(lv for lv in levels if lv > 0)

    def outcome_matrix(rs):  # (2, n_seeds): successes and episodes per seed
        m = np.zeros((2, len(seeds)))
        for r in rs:
            m[0, index[r["seed"]]] += bool(r["success"])
            m[1, index[r["seed"]]] += 1
        return m

    counts = bootstrap_counts(len(seeds), n_boot, np.random.default_rng(seed)).astype(np.float64)  # [B, S]

    def rates(rs):  # [B] resampled success rates (NaN when a replicate drew none of its seeds)
        m = outcome_matrix(rs)
        with np.errstate(invalid="ignore", divide="ignore"):
            return (counts @ m[0]) / (counts @ m[1])

    p0 = rates(oracle + levels.get(0.0, []))
    per_level = np.stack([rates(levels[lv]) for lv in positive], axis=1) if positive else np.zeros((n_boot, 0))
    results = []
    for b in range(n_boot):
        if not np.isfinite(p0[b]):
            continue
        vals = [v if np.isfinite(v) else -1.0 for v in per_level[b]]
        results.append(tolerance_from_rates(positive, vals, FRACTION * p0[b]))
    if not results:
        return ({"value": None, "status": "no_replicates", "next_level": None},) * 2
    results.sort(key=lambda t: (t["value"], t["status"] == "at_least_largest_level"))
    lo = results[int(np.floor(0.025 * (len(results) - 1)))]
    hi = results[int(np.ceil(0.975 * (len(results) - 1)))]
    return lo, hi


def tolerance_table(records: list[dict], refine: str = "") -> dict:
    """Per object name: its oracle rate, ``threshold`` = 0.9 * p0, and per noise family its
    success rate per level (level 0 = the oracle, 95 % Wilson intervals), the tolerance and its
    bootstrap interval ends ``tolerance_lo`` / ``tolerance_hi`` (module docstring)."""
    oracle, noise = noise_records(records, refine)
    table = {}
    for obj_id, name in objects_of(noise):
        ors = [r for r in oracle if r["obj_id"] == obj_id]
        ref = success_rate(ors) if ors else None
        p0 = ref["success_rate"] if ref else None
        threshold = None if p0 is None else FRACTION * p0
        families = {}
        by_family = defaultdict(lambda: defaultdict(list))
        for r in noise:
            if r["obj_id"] == obj_id and r.get("noise_level") is not None:
                by_family[family_of(r)][level_of(r)].append(r)
        for family in sorted(by_family):
            levels = by_family[family]
            rows = [{"level": 0.0, **success_rate(ors + levels.get(0.0, [])), "oracle": True}] if ors or 0.0 in levels else []
            rows += [{"level": lv, **success_rate(levels[lv]), "oracle": False} for lv in sorted(levels) if lv > 0]
            entry = {"unit": family_unit(family), "levels": rows, "status": "ok",
                     "tolerance": None, "tolerance_lo": None, "tolerance_hi": None}
            positive = [row for row in rows if row["level"] > 0]
            if not ors:
                entry["status"] = "no_oracle"
            elif p0 == 0:
                entry["status"] = "not_graspable"
            elif not positive:
                entry["status"] = "no_levels"
            else:
                lv = [row["level"] for row in positive]
                entry["tolerance"] = tolerance_from_rates(lv, [row["success_rate"] for row in positive], threshold)
                entry["tolerance_lo"], entry["tolerance_hi"] = bootstrap_tolerance(ors, levels, seed=obj_id)
            families[family] = entry
        table[name] = {"obj_id": obj_id, "oracle": ref, "threshold": threshold, "families": families}
    return table
