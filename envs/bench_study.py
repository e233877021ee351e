"""Issue 13's analysis of benchmark records: how much pose error a grasp tolerates, and which
pose metric predicts grasp success. Pure Python over ``records.jsonl`` dicts; no simulation.

Records are the dicts ``envs.bench_report`` reads (fields in ``envs.bench_record``) plus the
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

Three analyses, each a function of the records; :func:`study_summary` gathers them into one
strict-JSON dict (no NaN or inf: None), :func:`study_markdown` renders it, :func:`study_plots`
draws it.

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

**Rank correlation** (:func:`rank_correlation`), over all estimator labels of a run (oracle, every
noise family and level, learned and plug-in ones, refined or not): per estimator the success
rate and four pose metrics, each "higher is better":

- ``auc_adds``: AUC of ADD-S (``t6d.metrics.vocap_auc``, up to 0.1 m, misses inf);
- ``auc_add_s``: AUC of ADD(-S), the same of ``add_s``;
- ``acc_add_s_01d``: ADD(-S) 0.1d, the fraction of records with ``add_s < 0.1 * diameter``
  (``t6d.metrics.accuracy_below``). Records carry no diameter, so the caller passes
  ``diameters`` {obj_id: m} (``ObjectLibrary`` diameters); a record's own ``diameter`` field is
  used when present. Without a diameter for every object of the scope the metric is None;
- ``auc_pad``: AUC of the pad error, ``vocap_auc`` of ``pad_err_mm / 1000`` [m], up to 0.1 m.
  Chosen over a fraction under a threshold because it needs no gripper-specific threshold, it is
  on the same scale and rule as the two pose AUCs (so the comparison isolates *where* the error
  is measured, not how it is summarised), and it keeps the graded information a threshold throws
  away. A record without a pose is a miss (inf); a record with a pose but no pad error (no grasp
  planned from the true pose: the same scene for every estimator) is left out; an estimator none
  of whose records has the field (older runs) gets None.

Only the scenes every estimator of the scope ran enter (:func:`complete_scenes`; ``scenes_dropped``
counts the others), so all are ranked on the same scenes.
Kendall's tau-b (``scipy.stats.kendalltau``) between each metric's values and the success rates
across the estimators that have the metric; None when fewer than two estimators have it or a
ranking is constant (tau undefined). Bootstrap over episodes: the scenes (``obj_id``, ``seed``)
are resampled with replacement *jointly for all estimators* (a scene is the same for every
estimator), every estimator's records of the drawn scenes (with multiplicity) recomputed, tau
recomputed; 95 % percentile interval over the replicates where tau is defined
(``n_boot_valid``). Per object the scenes are that object's seeds. The best metric is the one with
the highest tau; for every other metric the summary says whether the two intervals overlap, and
gives the paired bootstrap interval of ``tau_best - tau_other`` (same replicates) and the fraction
of replicates where the best is higher. (Resampling adds ties and noise, so the percentile
interval of tau tends to lie below the point estimate and may even exclude it.) Cost: about
``n_boot * n_estimators * 3`` AUCs and ``n_boot * 4`` tau per scope (overall + each object):
about 25 s for 25 estimators x 5 objects x 20 seeds at 1000 replicates.
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.optimize import minimize
from scipy.special import expit, logit
from scipy.stats import kendalltau

from envs.bench_report import _by, success_in_bins, wilson_interval, wilson_yerr
from t6d.estimators import noise_family_unit, parse_noise_family
from t6d.metrics import accuracy_below, vocap_auc

FRACTION = 0.9  # the tolerance's threshold, as a fraction of the object's oracle success rate
TOLERANCE_BOOT = 1000  # bootstrap replicates of the tolerance's interval
NO_ROTATION_DEG = 1e-3  # a rotation error below this without an axis is none (t6d.metrics' round-off)
L2_PENALTY = 0.1  # on the logistic slopes of standardised components (log-odds per SD)
COMPONENTS = ("abs_trans_ray_mm", "trans_lateral_mm", "abs_rot_x_deg", "abs_rot_y_deg", "abs_rot_z_deg")
COMPONENT_UNITS = {"abs_trans_ray_mm": "mm", "trans_lateral_mm": "mm", "abs_rot_x_deg": "deg", "abs_rot_y_deg": "deg",
                   "abs_rot_z_deg": "deg"}
COMPONENT_TITLES = {"abs_trans_ray_mm": "|translation along the ray| [mm]",
                    "trans_lateral_mm": "translation across the ray [mm]",
                    **{f"abs_rot_{a}_deg": f"|rotation about the model's {a} axis| [deg]" for a in "xyz"}}
METRICS = ("auc_adds", "auc_add_s", "acc_add_s_01d", "auc_pad")
METRIC_NAMES = {"auc_adds": "AUC of ADD-S", "auc_add_s": "AUC of ADD(-S)", "acc_add_s_01d": "ADD(-S) 0.1d",
                "auc_pad": "AUC of pad error"}


# ---------------------------------------------------------------------------- records
def _refine(r: dict) -> str:
    return r.get("refine") or ""


def _family(r: dict) -> str:
    return r.get("noise_family") or ""


def _level(r: dict) -> float:
    return float(r.get("noise_level") or 0.0)


def _is_oracle(r: dict) -> bool:
    return r.get("kind") == "oracle"


def _noise_records(records, refine: str = "") -> tuple[list[dict], list[dict]]:
    """(oracle records, noise-family records) with the given ``refine``."""
    oracle = [r for r in records if _is_oracle(r) and _refine(r) == refine]
    noise = [r for r in records if not _is_oracle(r) and _family(r) and _refine(r) == refine]
    return oracle, noise


ISO_UNITS = {"iso_t": "mm", "iso_r": "deg", "iso": "mm/deg"}  # the isotropic Gaussian's families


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


def _rate(rs: list[dict]) -> dict:
    n, k = len(rs), sum(bool(r["success"]) for r in rs)
    return {"episodes": n, "successes": k, "success_rate": k / n if n else None,
            "ci95": list(wilson_interval(k, n)) if n else None}


def _objects(records) -> list[tuple[int, str]]:
    return sorted({(r["obj_id"], r["object"]) for r in records})


# ---------------------------------------------------------------------------- tolerance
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
    oracle, noise = _noise_records(records, refine)
    table = {}
    for obj_id, name in _objects(noise):
        ors = [r for r in oracle if r["obj_id"] == obj_id]
        ref = _rate(ors) if ors else None
        p0 = ref["success_rate"] if ref else None
        threshold = None if p0 is None else FRACTION * p0
        families = {}
        by_family = defaultdict(lambda: defaultdict(list))
        for r in noise:
            if r["obj_id"] == obj_id and r.get("noise_level") is not None:
                by_family[_family(r)][_level(r)].append(r)
        for family in sorted(by_family):
            levels = by_family[family]
            rows = [{"level": 0.0, **_rate(ors + levels.get(0.0, [])), "oracle": True}] if ors or 0.0 in levels else []
            rows += [{"level": lv, **_rate(levels[lv]), "oracle": False} for lv in sorted(levels) if lv > 0]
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


# ---------------------------------------------------------------------------- logistic fit
def _components(r: dict) -> list[float] | None:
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
    rows = [(c, _level(r)) for r in family_rs if _level(r) > 0 and (c := _components(r)) is not None]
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
    oracle, noise = _noise_records(records, refine)
    table = {}
    for obj_id, name in _objects(noise):
        ors = [r for r in oracle if r["obj_id"] == obj_id]
        nrs = [r for r in noise if r["obj_id"] == obj_id]
        used = [(c, bool(r["success"])) for r in ors + nrs if (c := _components(r)) is not None]
        fit = fit_logistic([c for c, _ in used], [s for _, s in used], penalty) if used else \
            {"fitted": False, "reason": "not fitted: no record has all error components"}
        entry = {"obj_id": obj_id, "n": len(used), "n_success": sum(s for _, s in used),
                 "n_excluded": len(ors) + len(nrs) - len(used), "features": list(COMPONENTS),
                 "units": [f"1/{COMPONENT_UNITS[c]}" for c in COMPONENTS], "penalty": penalty, **fit}
        if fit["fitted"]:
            p0 = _rate(ors)["success_rate"] if ors else None
            threshold = None if not p0 else FRACTION * p0
            entry["threshold"] = threshold
            entry["crossing"] = {}
            for family in sorted({_family(r) for r in nrs}):
                c = _crossing(fit, [r for r in nrs if _family(r) == family], threshold)
                entry["crossing"][family] = {**c, "unit": family_unit(family)}
        table[name] = entry
    return table


def predict(fit: dict, components) -> np.ndarray:
    """The fitted success probability at (n, 5) error components (:data:`COMPONENTS`: |ray|,
    lateral [mm]; |r_x|, |r_y|, |r_z| [deg])."""
    x = np.asarray(components, dtype=np.float64).reshape(-1, len(COMPONENTS))
    b = np.array([0.0 if c is None else c for c in fit["coef"]])
    return expit(fit["intercept"] + x @ b)


# ---------------------------------------------------------------------------- rank correlation
def _diameter(r: dict, diameters) -> float:
    if r.get("diameter") is not None:
        return float(r["diameter"])
    if diameters:
        d = diameters.get(r["obj_id"], diameters.get(str(r["obj_id"])))
        if d is not None:
            return float(d)
    return math.nan


def _m(v) -> float:
    return math.inf if v is None else float(v)


class _Estimator:
    """One estimator's records in a scope as arrays, with the scene index of each."""

    def __init__(self, rs: list[dict], scene_index: dict, diameters) -> None:
        self.scene = np.array([scene_index[(r["obj_id"], r["seed"])] for r in rs], dtype=np.intp)
        self.success = np.array([bool(r["success"]) for r in rs], dtype=np.float64)
        self.adds = np.array([_m(r.get("adds")) for r in rs])
        self.add_s = np.array([_m(r.get("add_s")) for r in rs])
        thr = np.array([0.1 * _diameter(r, diameters) for r in rs])
        self.thr = thr if np.all(np.isfinite(thr)) else None
        self.has_pad = any("pad_err_mm" in r for r in rs)
        # A pose without a pad error: no grasp from the true pose, left out; no pose: a miss.
        self.pad_keep = np.array([r.get("pad_err_mm") is not None or r.get("add_s") is None for r in rs], dtype=bool)
        self.pad = np.array([_m(r.get("pad_err_mm")) / 1000 for r in rs])

    def metrics(self, counts: np.ndarray | None = None) -> dict:
        """Success rate and pose metrics of the records, each repeated ``counts[scene]`` times."""
        w = np.ones(len(self.scene), dtype=np.intp) if counts is None else counts[self.scene]
        n = int(w.sum())
        if n == 0:
            return {"episodes": 0, "success_rate": None, **dict.fromkeys(METRICS)}
        out = {"episodes": n, "success_rate": float(np.repeat(self.success, w).mean()),
               "auc_adds": vocap_auc(np.repeat(self.adds, w)), "auc_add_s": vocap_auc(np.repeat(self.add_s, w)),
               "acc_add_s_01d": None if self.thr is None else
               accuracy_below(np.repeat(self.add_s, w), np.repeat(self.thr, w)), "auc_pad": None}
        wp = w[self.pad_keep]
        if self.has_pad and wp.sum() > 0:
            out["auc_pad"] = vocap_auc(np.repeat(self.pad[self.pad_keep], wp))
        return out


def kendall_tau(x, y) -> float | None:
    """Kendall's tau-b of two equally long sequences (``scipy.stats.kendalltau``); None when fewer
    than two pairs or a ranking is constant."""
    if len(x) < 2:
        return None
    tau = kendalltau(x, y, method="asymptotic").statistic  # the method only concerns the p-value
    return None if not np.isfinite(tau) else float(tau)


def _taus(per_estimator: list[dict]) -> dict:
    out = {}
    for metric in METRICS:
        pairs = [(m[metric], m["success_rate"]) for m in per_estimator
                 if m[metric] is not None and m["success_rate"] is not None]
        out[metric] = (kendall_tau([a for a, _ in pairs], [b for _, b in pairs]) if pairs else None, len(pairs))
    return out


def bootstrap_counts(n_scenes: int, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """(n_boot, n_scenes) multiplicities of the scenes in each bootstrap replicate (``n_scenes``
    draws with replacement); applied to every estimator alike."""
    draws = rng.integers(0, n_scenes, size=(n_boot, n_scenes))
    return np.stack([np.bincount(d, minlength=n_scenes) for d in draws]) if n_boot else np.zeros((0, n_scenes), int)


def _interval(values) -> list[float] | None:
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    return None if v.size == 0 else [float(np.percentile(v, 2.5)), float(np.percentile(v, 97.5))]


def _estimator_order(item):
    """The oracle, then noise by family and level, then the other noise, learned and plug-in estimators."""
    r = item[1][0]
    return (r.get("kind") != "oracle", not _family(r), r.get("kind") == "t6d", _family(r), _level(r),
            r.get("trans_sigma_mm") or 0, r.get("rot_sigma_deg") or 0, item[0][0])


def complete_scenes(records: list[dict]) -> tuple[list[dict], int]:
    """The records of the scenes (obj_id, seed) that every estimator label of ``records`` ran,
    and how many scenes were dropped: a ranking compares estimators on the same scenes (an
    object the oracle never lifted runs no noise family, a partial run lacks some)."""
    labels = {r["estimator"] for r in records}
    ran = defaultdict(set)
    for r in records:
        ran[(r["obj_id"], r["seed"])].add(r["estimator"])
    keep = {scene for scene, have in ran.items() if have == labels}
    return [r for r in records if (r["obj_id"], r["seed"]) in keep], len(ran) - len(keep)


def _rank_scope(records: list[dict], diameters, n_boot: int, rng: np.random.Generator) -> dict:
    records, dropped = complete_scenes(records)
    scenes = sorted({(r["obj_id"], r["seed"]) for r in records})
    index = {s: i for i, s in enumerate(scenes)}
    groups = sorted(_by(records, "estimator").items(), key=_estimator_order)
    estimators = {label: _Estimator(rs, index, diameters) for (label,), rs in groups}
    point = {label: e.metrics() for label, e in estimators.items()}
    taus = _taus(list(point.values()))
    boot = {metric: [] for metric in METRICS}
    for counts in bootstrap_counts(len(scenes), n_boot, rng):
        for metric, (tau, _) in _taus([e.metrics(counts) for e in estimators.values()]).items():
            boot[metric].append(tau)
    tau_table = {metric: {"name": METRIC_NAMES[metric], "tau": taus[metric][0], "ci95": _interval(boot[metric]),
                          "n_estimators": taus[metric][1], "n_boot_valid": sum(t is not None for t in boot[metric])}
                 for metric in METRICS}
    return {"scenes": len(scenes), "scenes_dropped": dropped, "records": len(records), "estimators": point,
            "tau": tau_table,
            "best": _best(tau_table, boot)}


def _overlap(a, b) -> bool | None:
    return None if a is None or b is None else bool(a[0] <= b[1] and b[0] <= a[1])


def _best(tau_table: dict, boot: dict) -> dict:
    defined = [m for m in METRICS if tau_table[m]["tau"] is not None]
    if not defined:
        return {"metric": None, "name": None, "tau": None, "ci95": None, "ties": [], "versus": {}}
    best = max(defined, key=lambda m: tau_table[m]["tau"])  # the first of METRICS among equals
    versus = {}
    for m in defined:
        if m == best:
            continue
        diffs = [a - b for a, b in zip(boot[best], boot[m]) if a is not None and b is not None]
        versus[m] = {"tau": tau_table[m]["tau"],
                     "intervals_overlap": _overlap(tau_table[best]["ci95"], tau_table[m]["ci95"]),
                     "diff_ci95": _interval(diffs),
                     "p_best_higher": float(np.mean(np.array(diffs) > 0)) if diffs else None}
    return {"metric": best, "name": METRIC_NAMES[best], "tau": tau_table[best]["tau"], "ci95": tau_table[best]["ci95"],
            "ties": [m for m in defined if m != best and tau_table[m]["tau"] == tau_table[best]["tau"]],
            "versus": versus}


def rank_correlation(records: list[dict], n_boot: int = 1000, seed: int = 0, *, diameters: dict | None = None,
                     per_object: bool = True) -> dict:
    """Kendall's tau-b between each pose metric's ranking of the estimators and their ranking by
    grasp success, with scene-bootstrap intervals; overall and per object (module docstring).

    Args:
        records: benchmark records of one run.
        n_boot: bootstrap replicates (0: no intervals).
        seed: of the bootstrap (per object, the generator is seeded by ``[seed, obj_id]``).
        diameters: obj_id -> model diameter [m], for ADD(-S) 0.1d.
        per_object: also per object.
    """
    out = {"metrics": {m: METRIC_NAMES[m] for m in METRICS}, "n_boot": n_boot, "seed": seed,
           "overall": _rank_scope(records, diameters, n_boot, np.random.default_rng(seed)), "per_object": {}}
    if per_object:
        for obj_id, name in _objects(records):
            rs = [r for r in records if r["obj_id"] == obj_id]
            out["per_object"][name] = {"obj_id": obj_id,
                                       **_rank_scope(rs, diameters, n_boot, np.random.default_rng([seed, obj_id]))}
    return out


# ---------------------------------------------------------------------------- summary, report
def json_safe(value):
    """``value`` with NaN / inf as None, tuples as lists, numpy scalars as Python ones (strict JSON)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def study_summary(records: list[dict], diameters: dict | None = None, *, n_boot: int = 1000, seed: int = 0) -> dict:
    """The three analyses as one strict-JSON dict: ``{"fraction", "tolerance", "logistic",
    "rank_correlation"}`` (``json.dumps(..., allow_nan=False)`` works)."""
    return json_safe({"fraction": FRACTION, "tolerance": tolerance_table(records), "logistic": logistic_table(records),
                      "rank_correlation": rank_correlation(records, n_boot, seed, diameters=diameters)})


def _g(x, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}g}"


def _tol_value(t: dict | None) -> str:
    if t is None:
        return "-"
    if t["status"] == "below_first_level":
        return f"<{t['next_level']:g}"
    if t["status"] == "at_least_largest_level":
        return f">={t['value']:g}"
    return f"{t['value']:g}"


def _tol_cell(entry: dict | None) -> str:
    if entry is None:
        return "-"
    if entry["status"] != "ok":
        return {"not_graspable": "n/a (oracle 0 %)", "no_oracle": "n/a (no oracle)"}.get(entry["status"], "n/a")
    return (f"{_tol_value(entry['tolerance'])} [{_tol_value(entry['tolerance_lo'])}, "
            f"{_tol_value(entry['tolerance_hi'])}] {entry['unit']}")


def _tau_cell(t: dict) -> str:
    if t["tau"] is None:
        return "-"
    ci = t["ci95"]
    return f"{t['tau']:.2f}" + ("" if ci is None else f" [{ci[0]:.2f}, {ci[1]:.2f}]")


def best_sentence(scope: dict, where: str = "overall") -> str:
    """One sentence naming the metric whose ranking of the estimators best matches grasp success."""
    best = scope["best"]
    if best["metric"] is None:
        return f"No pose metric's Kendall's tau with grasp success is defined {where} (fewer than two estimators " \
               "or a constant ranking)."
    ci = best["ci95"]
    s = f"{where[0].upper() + where[1:]}, **{best['name']}** predicts grasp success best (tau-b = {best['tau']:.2f}"
    s += ")" if ci is None else f", 95 % [{ci[0]:.2f}, {ci[1]:.2f}])"
    overlapping = [METRIC_NAMES[m] for m, v in best["versus"].items() if v["intervals_overlap"] and m not in best["ties"]]
    if best["ties"]:
        s += f", tied with {', '.join(METRIC_NAMES[m] for m in best['ties'])}"
    if ci is None:
        return s + " (no bootstrap intervals)."
    if overlapping:
        return s + f"; its interval overlaps those of {', '.join(overlapping)}, so its lead over them is not resolved."
    return s + ("." if best["ties"] else "; its interval overlaps no other metric's.")


def study_markdown(study: dict) -> list[str]:
    """report.md sections of :func:`study_summary`'s dict, as lines."""
    lines = ["## Grasp tolerance to pose error", "",
             f"Tolerance = the largest noise level up to which every level's grasp success stays >= {FRACTION:g} x the "
             "object's oracle success; [lo, hi] = its 95 % interval, the 2.5 / 97.5 percentiles of the same rule over "
             f"{TOLERANCE_BOOT} bootstrap replicates of the seeds (the oracle and every level resampled alike). `<L`: "
             "the first level already fails; `>=L`: no level fails.", ""]
    tol = study["tolerance"]
    families = sorted({f for o in tol.values() for f in o["families"]})
    if tol:
        lines += ["| Object | oracle [%] | " + " | ".join(families) + " |", "|---|---:|" + "---:|" * len(families)]
        for name, o in tol.items():
            ref = o["oracle"]
            oracle = "-" if ref is None else f"{100 * ref['success_rate']:.1f} ({ref['episodes']})"
            cells = [_tol_cell(o["families"].get(f)) for f in families]
            lines.append(f"| {name} | {oracle} | " + " | ".join(cells) + " |")
    else:
        lines.append("No noise-family records.")
    lines += ["", "## Logistic fit of grasp success on the error components", "",
              "P(success) = sigmoid(b0 + b_ray |ray| + b_lat lateral + b_rx |r_x| + b_ry |r_y| + b_rz |r_z|) per "
              "object (penalised ML; r = the rotation error's vector in the object frame); "
              "fitted tolerance per family = the level where the fit along the family's mean error crosses "
              f"{FRACTION:g} x oracle success.", ""]
    logi = study["logistic"]
    if logi:
        lines += ["| Object | n | b0 | b_ray [1/mm] | b_lat [1/mm] | b_rx [1/deg] | b_ry [1/deg] | b_rz [1/deg] | "
                  "pseudo-R2 | fitted tolerance |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
        for name, f in logi.items():
            if not f["fitted"]:
                lines.append(f"| {name} | {f['n']} | {f['reason']} | | | | | | | |")
                continue
            cross = "; ".join(f"{fam} {_g(c['level'])} {c['unit']}"
                              + ("" if c["status"] == "crosses" else f" ({c['status']})")
                              for fam, c in f["crossing"].items())
            lines.append(f"| {name} | {f['n']} | {f['intercept']:.2f} | " + " | ".join(_g(c) for c in f["coef"])
                         + f" | {f['pseudo_r2']:.2f} | {cross} |")
    else:
        lines.append("No noise-family records.")
    rank = study["rank_correlation"]
    lines += ["", "## Which pose metric predicts grasp success: Kendall's tau-b across estimators", "",
              "Ranking of the estimators by each pose metric vs. by grasp success; 95 % intervals from "
              f"{rank['n_boot']} bootstrap resamples of the scenes (object, seed), joint for all estimators.", "",
              "| Scope | estimators | " + " | ".join(METRIC_NAMES[m] for m in METRICS) + " | best |",
              "|---|---:|" + "---:|" * len(METRICS) + "---|"]
    scopes = [("**all**", rank["overall"])] + list(rank["per_object"].items())
    for name, scope in scopes:
        cells = [_tau_cell(scope["tau"][m]) for m in METRICS]
        best = scope["best"]["name"] or "-"
        lines.append(f"| {name} | {len(scope['estimators'])} | " + " | ".join(cells) + f" | {best} |")
    lines += ["", best_sentence(rank["overall"]), "", "Per estimator (all objects) [%]:", "",
              "| Estimator | episodes | success | " + " | ".join(METRIC_NAMES[m] for m in METRICS) + " |",
              "|---|---:|---:|" + "---:|" * len(METRICS)]
    for label, m in rank["overall"]["estimators"].items():
        lines.append(f"| {label} | {m['episodes']} | {_pct(m['success_rate'])} | "
                     + " | ".join(_pct(m[k]) for k in METRICS) + " |")
    return lines + [""]


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


# ---------------------------------------------------------------------------- plots
EDGES = {"mm": np.array([0.0, 1, 2, 5, 10, 15, 20, 30, 50, np.inf]),
         "deg": np.array([0.0, 1, 2, 5, 10, 15, 20, 30, 45, np.inf])}


def study_plots(records: list[dict], out_dir: str | Path, diameters: dict | None = None) -> list[Path]:
    """Per object with noise-family records ``study_<obj_id>_<name>.png``: success vs level per family
    (95 % Wilson intervals, the 0.9 x oracle line) and success vs each error component (binned,
    with the logistic fit's mean prediction per bin); and ``rank_correlation.png``: each pose
    metric vs success across estimators (all objects)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    paths = []
    tol, logi = tolerance_table(records), logistic_table(records)
    oracle, noise = _noise_records(records)
    for name, o in tol.items():
        obj_id = o["obj_id"]
        groups = defaultdict(list)
        for family, entry in o["families"].items():
            groups[entry["unit"] or "level"].append(family)
        used = [(c, bool(r["success"])) for r in oracle + noise
                if r["obj_id"] == obj_id and (c := _components(r)) is not None]
        # top row: success vs level per unit group; bottom row: success vs each error component
        cols = max(len(groups), len(COMPONENTS) if used else 0, 1)
        rows_ = 2 if used else 1
        fig, grid = plt.subplots(rows_, cols, figsize=(3.6 * cols, 3.2 * rows_), squeeze=False, sharey=True)
        for ax in grid[0, len(groups):]:
            ax.axis("off")
        axes = list(grid[0, :len(groups)]) + (list(grid[1, :len(COMPONENTS)]) if used else [])
        for ax, (unit, fams) in zip(axes, sorted(groups.items())):
            for family in fams:
                rows = o["families"][family]["levels"]
                rates = [row["success_rate"] for row in rows]
                ax.errorbar([row["level"] for row in rows], rates,
                            yerr=wilson_yerr(rates, [row["ci95"] for row in rows]),
                            capsize=3, marker="o", ms=3, label=family)
            if o["threshold"] is not None:
                ax.axhline(o["threshold"], color="gray", ls="--", lw=1, label=f"{FRACTION:g} x oracle")
            ax.set_xlabel(f"noise level [{unit}]", fontsize=8)
            ax.set_title("success vs noise level", fontsize=9)
            ax.legend(fontsize=7)
        if used:
            comps = np.array([c for c, _ in used])
            success = np.array([s for _, s in used])
            fit = logi.get(name, {})
            for j, (ax, comp) in enumerate(zip(axes[len(groups):], COMPONENTS)):
                bins = success_in_bins(comps[:, j], success, EDGES[COMPONENT_UNITS[comp]])
                x = np.arange(len(bins))
                rates = [b["rate"] for b in bins]
                ax.bar(x, rates, yerr=wilson_yerr(rates, [b["ci95"] for b in bins]), capsize=3, color="tab:blue",
                       alpha=0.8)
                if fit.get("fitted"):
                    ax.plot(x, [float(predict(fit, comps[b["mask"]]).mean()) for b in bins], "kx", label="logistic fit")
                    ax.legend(fontsize=7)
                ax.set_xticks(x, [f"<{b['hi']:g}" if np.isfinite(b["hi"]) else f">{b['lo']:g}" for b in bins],
                              rotation=45, fontsize=7)
                ax.set_xlabel(COMPONENT_TITLES[comp], fontsize=8)
                ax.set_title("success vs error component", fontsize=9)
        for ax in axes:
            ax.set_ylim(0, 1.05)
        for row in grid:
            row[0].set_ylabel("grasp success rate")
        fig.suptitle(f"{name}: grasp tolerance to pose error (95 % Wilson intervals)")
        fig.tight_layout(rect=(0, 0, 1, 0.95))  # room for the title
        paths.append(out / f"study_{obj_id:02d}_{re.sub(r'[^A-Za-z0-9_.-]', '_', name)}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

    if records:
        point = rank_correlation(records, n_boot=0, diameters=diameters, per_object=False)["overall"]
        fig, axes = plt.subplots(1, len(METRICS), figsize=(4 * len(METRICS), 3.4), sharey=True)
        for ax, metric in zip(axes, METRICS):
            pts = [(m[metric], m["success_rate"]) for m in point["estimators"].values() if m[metric] is not None]
            if pts:
                ax.scatter([100 * a for a, _ in pts], [b for _, b in pts], s=14, color="tab:blue")
            tau = point["tau"][metric]["tau"]
            ax.set_title(f"{METRIC_NAMES[metric]} (tau-b {_g(tau, 2)})", fontsize=9)
            ax.set_xlabel(f"{METRIC_NAMES[metric]} [%]", fontsize=8)
            ax.set_ylim(0, 1.05)
        axes[0].set_ylabel("grasp success rate")
        fig.suptitle("Pose metric vs. grasp success, one point per estimator (all objects)")
        fig.tight_layout(rect=(0, 0, 1, 0.94))
        paths.append(out / "rank_correlation.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths
