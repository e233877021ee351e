"""Statistics shared by the report and the study: the Wilson interval of a success rate, success
in bins of an error, bootstrap multiplicities and the percentile interval of their replicates,
the seed-resampled interval of a median, and records grouped by their fields."""

from __future__ import annotations

import math

import numpy as np


def median_or_none(values) -> float | None:
    """The median of the values that are not None; None when there are none."""
    v = [x for x in values if x is not None]
    return float(np.median(v)) if v else None


def number_or_dash(x, fmt: str = "{:.2f}") -> str:
    """``x`` formatted for a report's table cell; "-" for None."""
    return "-" if x is None else fmt.format(x)


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion (Wilson, JASA 1927)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def success_in_bins(values, success, edges) -> list[dict]:
    """Success rate in the bins ``[edges[i], edges[i+1])`` of ``values`` (an infinite last edge
    takes everything from its lower edge on, inf included), with 95 % Wilson intervals; empty
    bins are left out. Each bin: ``lo``, ``hi``, ``n``, ``rate``, ``ci95``, ``mask`` (the values in it)."""
    values, success = np.asarray(values, dtype=np.float64), np.asarray(success, dtype=bool)
    bins = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (values >= lo) & (values < hi) if np.isfinite(hi) else values >= lo
        n, k = int(sel.sum()), int(success[sel].sum())
        if n:
            bins.append({"lo": float(lo), "hi": float(hi), "n": n, "rate": k / n, "ci95": wilson_interval(k, n),
                         "mask": sel})
    return bins


def wilson_yerr(rates, cis) -> np.ndarray:
    """(2, n) matplotlib ``yerr`` of success rates and their (lo, hi) intervals, clipped at 0:
    at k = 0 or k = n the Wilson bound equals the rate up to rounding."""
    return np.clip(np.array([[r - c[0], c[1] - r] for r, c in zip(rates, cis)]).T.reshape(2, -1), 0.0, None)


def bootstrap_counts(n_scenes: int, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """(n_boot, n_scenes) multiplicities of the scenes in each bootstrap replicate (``n_scenes``
    draws with replacement); applied to every estimator alike."""
    draws = rng.integers(0, n_scenes, size=(n_boot, n_scenes))
    return np.stack([np.bincount(d, minlength=n_scenes) for d in draws]) if n_boot else np.zeros((0, n_scenes), int)


def clustered_median_ci(groups, n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> tuple[float, float] | None:
    """Percentile-bootstrap interval (``level``) of the median of all the values of ``groups``,
    resampling whole groups: a benchmark's seeds, whose episodes share the seed's draws (in a
    ``single`` scene every object of a seed is seen from the same distance, elevation and
    azimuth, so their errors are not independent, and resampling episodes would give too narrow
    an interval). Empty groups are left out; None when no value is left. Deterministic for a
    given ``seed`` (and the groups' order)."""
    groups = [np.asarray(g, dtype=np.float64).ravel() for g in groups]
    groups = [g for g in groups if g.size]
    if not groups:
        return None
    values = np.concatenate(groups)
    owner = np.repeat(np.arange(len(groups)), [g.size for g in groups])
    counts = bootstrap_counts(len(groups), n_boot, np.random.default_rng(seed))
    return percentile_interval([np.median(np.repeat(values, c[owner])) for c in counts], level)


def percentile_interval(values, level: float = 0.95) -> tuple[float, float] | None:
    """The central ``level`` percentile interval of bootstrap replicates (the 2.5 and 97.5
    percentiles at 0.95); None values are left out, None when none is left."""
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if v.size == 0:
        return None
    lo, hi = np.percentile(v, [50 - 50 * level, 50 + 50 * level])
    return float(lo), float(hi)
