"""Values made safe for strict JSON (``json.dumps(..., allow_nan=False)``), by one rule: a
non-finite float (NaN, +-inf) becomes None. Used by the envs' info dicts (which must also compare
equal across identical episodes: NaN != NaN), the benchmark's records and its summaries."""

from __future__ import annotations

import math

import numpy as np


def finite_or_none(value) -> float | None:
    """``float(value)``, or None when it is None or not finite."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def non_finite_to_none(info: dict) -> dict:
    """``info`` with every non-finite float (in nested dicts too) replaced by None; other
    values, arrays included, are kept as they are."""
    out = {}
    for k, v in info.items():
        if isinstance(v, dict):
            v = non_finite_to_none(v)
        elif isinstance(v, float):
            v = finite_or_none(v)
        out[k] = v
    return out


def json_safe(value):
    """``value`` as strict JSON: non-finite floats as None, tuples and arrays as lists, numpy
    scalars as Python ones, dict keys as strings (recursively)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return finite_or_none(value)
    return value
