"""The study's reading of benchmark records: which records are the oracle and which a
noise family, their levels and units, success rates, and the five error components.

Records are the dicts ``benchmark.report`` reads (fields in ``benchmark.record``) plus the
noise-study fields (missing or None in older records, which then simply do not enter the parts
that need them): ``noise_family`` ("" for estimators that are not noise; a structured family
"ray", "lateral", "rot_x", "rot_y", "rot_z", "rot_close", "rot_approach" or a "+"-joined
combination (``t6d.estimators.parse_noise_family``); the isotropic Gaussian as "iso_t"
(translation only), "iso_r" (rotation only) or "iso" (both, no level)), ``noise_level`` (the
family's magnitude: mm for translation families and "iso_t", deg for rotation ones and "iso_r",
the same number for each part of a combination, whose unit is "mm/deg"; None for "iso"),
``trans_ray_mm`` (signed, along the camera ray), ``trans_lateral_mm`` (>= 0, across it),
``rot_err_deg``, ``rot_axis_obj`` and ``pad_err_mm`` (mean displacement of the two pad centres
of the grasp planned from the true pose, estimated vs true pose; None for no pose or no grasp).
"""

from __future__ import annotations

import math

import numpy as np

from benchmark.stats import wilson_interval
from t6d.estimators import noise_family_unit, parse_noise_family

FRACTION = 0.9  # the tolerance's threshold, as a fraction of the object's oracle success rate
NO_ROTATION_DEG = 1e-3  # a rotation error below this without an axis is none (t6d.metrics' round-off)
COMPONENTS = ("abs_trans_ray_mm", "trans_lateral_mm", "abs_rot_x_deg", "abs_rot_y_deg", "abs_rot_z_deg")
COMPONENT_UNITS = {"abs_trans_ray_mm": "mm", "trans_lateral_mm": "mm", "abs_rot_x_deg": "deg", "abs_rot_y_deg": "deg",
                   "abs_rot_z_deg": "deg"}
COMPONENT_TITLES = {"abs_trans_ray_mm": "|translation along the ray| [mm]",
                    "trans_lateral_mm": "translation across the ray [mm]",
                    **{f"abs_rot_{a}_deg": f"|rotation about the model's {a} axis| [deg]" for a in "xyz"}}
ISO_UNITS = {"iso_t": "mm", "iso_r": "deg", "iso": "mm/deg"}  # the isotropic Gaussian's families


def refine_of(r: dict) -> str:
    return r.get("refine") or ""


def family_of(r: dict) -> str:
    return r.get("noise_family") or ""


def level_of(r: dict) -> float:
    return float(r.get("noise_level") or 0.0)


def is_oracle(r: dict) -> bool:
    return r.get("kind") == "oracle"


def noise_records(records, refine: str = "") -> tuple[list[dict], list[dict]]:
    """(oracle records, noise-family records) with the given ``refine``."""
    oracle = [r for r in records if is_oracle(r) and refine_of(r) == refine]
    noise = [r for r in records if not is_oracle(r) and family_of(r) and refine_of(r) == refine]
    return oracle, noise


def family_unit(family: str) -> str:
    """The unit of a noise family's level: "mm" (translation parts), "deg" (rotation parts),
    "mm/deg" (a mixed combination, or "iso"), "" for a family ``t6d.estimators`` does not know."""
    if family in ISO_UNITS:
        return ISO_UNITS[family]
    try:
        parse_noise_family(family)
    except ValueError:
        return ""
    return noise_family_unit(family) or "mm/deg"


def success_rate(rs: list[dict]) -> dict:
    n, k = len(rs), sum(bool(r["success"]) for r in rs)
    return {"episodes": n, "successes": k, "success_rate": k / n if n else None,
            "ci95": list(wilson_interval(k, n)) if n else None}


def objects_of(records) -> list[tuple[int, str]]:
    return sorted({(r["obj_id"], r["object"]) for r in records})


def error_components(r: dict) -> list[float] | None:
    """:data:`COMPONENTS` of a record, or None when one is missing (no pose; a rotation error
    without its axis)."""
    values = (r.get("trans_ray_mm"), r.get("trans_lateral_mm"), r.get("rot_err_deg"))
    if any(v is None for v in values) or not all(math.isfinite(float(v)) for v in values):
        return None
    axis = r.get("rot_axis_obj")
    if axis is None:  # no axis: no rotation (the angle's arccos leaves ~1e-6 deg of round-off)
        if float(values[2]) > NO_ROTATION_DEG:
            return None
        axis = (0.0, 0.0, 0.0)
    rot = np.abs(float(values[2]) * np.asarray(axis, dtype=np.float64))
    return [abs(float(values[0])), float(values[1]), *(float(v) for v in rot)]
