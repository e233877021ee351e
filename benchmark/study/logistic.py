"""Grasp success on the error components, a penalised logistic fit.

**Logistic fit** (:func:`logistic_table`), per object, over the same records (noise families
and the oracle, raw) that have all five error components: ``P(success) = sigmoid(b0 +
b_ray * |trans_ray_mm| + b_lat * trans_lateral_mm + b_rx |r_x| + b_ry |r_y| + b_rz |r_z|)``, where
``r = rot_err_deg * rot_axis_obj`` is the rotation error's vector in the object frame [deg] (so a
turn about each model axis has its own slope; a grasp-axis turn projects onto them). Maximum likelihood
(``scipy.optimize.minimize``, L-BFGS-B, analytic gradient) with an L2 penalty
``L2_PENALTY / 2 * |beta|^2`` on the slopes of the components scaled by their standard deviation
(not on the intercept), so separable data stays finite; a component constant over the object's
records is left out (coefficient None). Coefficients are reported per mm / per deg, ``b0`` is the
log-odds at zero error. Per family the fitted tolerance: the family's mean error components per
unit level ``d`` (over its records with level > 0, component / level) define the line
``level * d``; the fitted tolerance is the level where ``sigmoid(b0 + level * b . d)`` crosses
``0.9 * p0`` (closed form). Status "crosses" (within the levels run), "beyond_largest_level"
(extrapolated), "below_zero" (the fit is under the threshold at zero error: level 0),
"never_crosses" (the fit does not fall along the family), "no_threshold" (no oracle or
``p0 == 0``). An object whose records are all successes or all failures, or too few, gets
``{"fitted": False, "reason": "not fitted: ..."}``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize
from scipy.special import expit, logit

from benchmark.study.records import (COMPONENT_UNITS, COMPONENTS, FRACTION, error_components, family_of, family_unit,
                                     level_of, noise_records, objects_of, success_rate)

L2_PENALTY = 0.1  # on the logistic slopes of standardised components (log-odds per SD)


def fit_logistic(x, y, penalty: float = L2_PENALTY) -> dict:
    """Penalised maximum-likelihood logistic regression ``P(y) = sigmoid(b0 + x @ b)``.

    Args:
        x: (n, k) features (error components, >= 0); constant columns are left out.
        y: (n,) booleans.
        penalty: L2 weight on the slopes of the standardised features (intercept unpenalised).

    Returns:
        ``{"fitted": True, "intercept", "coef" (k, None for a left-out column), "converged",
        "log_likelihood", "null_log_likelihood", "pseudo_r2" (McFadden)}``, or
        ``{"fitted": False, "reason": "not fitted: ..."}``.
    """
    x = np.asarray(x, dtype=np.float64).reshape(len(y), -1)
    y = np.asarray(y, dtype=bool)
    n, k = x.shape
    if n < 2:
        return {"fitted": False, "reason": f"not fitted: {n} record(s) with error components"}
    if y.all() or not y.any():
        return {"fitted": False, "reason": f"not fitted: all {n} records are {'successes' if y.all() else 'failures'}"}
    scale = x.std(axis=0)
    keep = scale > 0
    z = x[:, keep] / scale[keep]
    yf = y.astype(np.float64)

    def objective(theta):
        eta = theta[0] + z @ theta[1:]
        beta = theta[1:]
        f = np.sum(np.logaddexp(0.0, eta) - yf * eta) + 0.5 * penalty * beta @ beta
        g = expit(eta) - yf
        return f, np.concatenate(([g.sum()], z.T @ g + penalty * beta))

    p = yf.mean()
    theta0 = np.concatenate(([logit(p)], np.zeros(z.shape[1])))
    res = minimize(objective, theta0, jac=True, method="L-BFGS-B", options={"maxiter": 1000})
    theta = res.x
    eta = theta[0] + z @ theta[1:]
    ll = float(-np.sum(np.logaddexp(0.0, eta) - yf * eta))
    ll0 = float(n * (p * math.log(p) + (1 - p) * math.log(1 - p)))
    coef, j = [], 1
    for c in range(k):
        if keep[c]:
            coef.append(float(theta[j] / scale[c]))
            j += 1
        else:
            coef.append(None)
    return {"fitted": True, "intercept": float(theta[0]), "coef": coef, "converged": bool(res.success),
            "log_likelihood": ll, "null_log_likelihood": ll0, "pseudo_r2": 1.0 - ll / ll0}


def _crossing(fit: dict, family_rs: list[dict], threshold: float | None) -> dict:
    """The level at which the fit, along the family's mean error per unit level, crosses the threshold."""
    out = {"level": None, "status": "no_threshold", "direction": None}
    if threshold is None or threshold <= 0:
        return out
    rows = [(c, level_of(r)) for r in family_rs if level_of(r) > 0 and (c := error_components(r)) is not None]
    if not rows:
        return {**out, "status": "no_levels"}
    d = np.mean([np.asarray(c) / lv for c, lv in rows], axis=0)  # components per unit level
    b = np.array([0.0 if c is None else c for c in fit["coef"]])
    slope, target = float(b @ d), float(logit(threshold))
    out["direction"] = [float(v) for v in d]
    if fit["intercept"] <= target:
        return {**out, "level": 0.0, "status": "below_zero"}
    if slope >= 0:
        return {**out, "status": "never_crosses"}
    level = (target - fit["intercept"]) / slope
    top = max(lv for _, lv in rows)
    return {**out, "level": float(level), "status": "crosses" if level <= top else "beyond_largest_level"}


def logistic_table(records: list[dict], refine: str = "", penalty: float = L2_PENALTY) -> dict:
    """Per object name: the logistic fit of success on the error components over its noise and
    oracle records, and per noise family the fitted tolerance (module docstring)."""
    oracle, noise = noise_records(records, refine)
    table = {}
    for obj_id, name in objects_of(noise):
        ors = [r for r in oracle if r["obj_id"] == obj_id]
        nrs = [r for r in noise if r["obj_id"] == obj_id]
        used = [(c, bool(r["success"])) for r in ors + nrs if (c := error_components(r)) is not None]
        fit = fit_logistic([c for c, _ in used], [s for _, s in used], penalty) if used else \
            {"fitted": False, "reason": "not fitted: no record has all error components"}
        entry = {"obj_id": obj_id, "n": len(used), "n_success": sum(s for _, s in used),
                 "n_excluded": len(ors) + len(nrs) - len(used), "features": list(COMPONENTS),
                 "units": [f"1/{COMPONENT_UNITS[c]}" for c in COMPONENTS], "penalty": penalty, **fit}
        if fit["fitted"]:
            p0 = success_rate(ors)["success_rate"] if ors else None
            threshold = None if not p0 else FRACTION * p0
            entry["threshold"] = threshold
            entry["crossing"] = {}
            for family in sorted({family_of(r) for r in nrs}):
                c = _crossing(fit, [r for r in nrs if family_of(r) == family], threshold)
                entry["crossing"][family] = {**c, "unit": family_unit(family)}
        table[name] = entry
    return table


def predict(fit: dict, components) -> np.ndarray:
    """The fitted success probability at (n, 5) error components (:data:`COMPONENTS`: |ray|,
    lateral [mm]; |r_x|, |r_y|, |r_z| [deg])."""
    x = np.asarray(components, dtype=np.float64).reshape(-1, len(COMPONENTS))
    b = np.array([0.0 if c is None else c for c in fit["coef"]])
    return expit(fit["intercept"] + x @ b)
