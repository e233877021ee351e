"""Detection and pose error against how much of an object is visible: what a pile asks of a
detector (targets half hidden by their neighbours), beside the per-object tables.

An instance counts as *detected at threshold T* when the prediction PoseCNN's protocol picks for
it (:func:`t6d.pose_table.select_posecnn`: the highest-scoring detection of its class in its
image) exists, has a usable pose and scores >= T. A *false positive* is a detection scoring >= T
of a class absent from its image (the rule `t6d.evaluate.detection_score_threshold` trades off).
Visibility is BOP's ``visib_fract`` (``scene_gt_info.json``), the visible share of the object's
silhouette in [0, 1].
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from sim.units import m_to_mm
from t6d.pose_table import GtPose, PoseEstimate, PoseRecord

# Bin edges of the visible fraction; the last bin includes 1.0.
VISIBILITY_EDGES = (0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0)
RECALL_MIN_VISIB = 0.3  # issue 53: recall on targets >= 30 % visible, the benchmark's pile target rule


@dataclass(frozen=True)
class VisibilityRow:
    """One visibility bin ``[lo, hi)`` (``hi`` included for the last): instances, those detected at
    the threshold, and the median errors of those [mm], [deg] (NaN when none)."""

    lo: float
    hi: float
    instances: int
    detected: int
    median_ray_mm: float
    median_lateral_mm: float
    median_rot_deg: float

    @property
    def recall(self) -> float:
        return self.detected / self.instances if self.instances else math.nan


def detected_at(records: Sequence[PoseRecord], threshold: float) -> np.ndarray:
    """[M] bool: the record's picked estimate exists, is usable and scores >= ``threshold``."""
    return np.array([r.detected and math.isfinite(r.score) and r.score >= threshold for r in records], dtype=bool)


def visibility_table(gts: Sequence[GtPose], records: Sequence[PoseRecord], threshold: float,
                     edges: Sequence[float] = VISIBILITY_EDGES) -> list[VisibilityRow]:
    """Rows per visibility bin of ``gts`` (``records``: :func:`t6d.pose_table.evaluate_poses` of
    them, in their order); instances without a visible fraction are left out."""
    if len(gts) != len(records):
        raise ValueError(f"{len(gts)} ground-truth instances but {len(records)} records")
    visib = np.array([g.visib_fract for g in gts], dtype=float)
    hit = detected_at(records, threshold)
    rows = []
    for k, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        last = k == len(edges) - 2
        inside = (visib >= lo) & ((visib <= hi) if last else (visib < hi))
        chosen = [r for r, h, i in zip(records, hit, inside) if h and i]
        rows.append(VisibilityRow(float(lo), float(hi), int(inside.sum()), len(chosen), *_medians(chosen)))
    return rows


def recall_at_visibility(gts: Sequence[GtPose], records: Sequence[PoseRecord], threshold: float,
                         min_visib: float = RECALL_MIN_VISIB) -> tuple[int, int]:
    """``(detected, instances)`` among the instances at least ``min_visib`` visible."""
    visib = np.array([g.visib_fract for g in gts], dtype=float)
    keep = visib >= min_visib
    return int((detected_at(records, threshold) & keep).sum()), int(keep.sum())


def false_positives(gts: Iterable[GtPose], estimates: Iterable[PoseEstimate], threshold: float) -> tuple[int, int]:
    """``(false positives, frames)``: detections scoring >= ``threshold`` of a class absent from
    their image, and the number of images with ground truth."""
    present: dict[tuple[int, int], set[int]] = {}
    for g in gts:
        present.setdefault((g.scene_id, g.im_id), set()).add(g.obj_id)
    false = sum(1 for e in estimates if math.isfinite(e.score) and e.score >= threshold
                and e.obj_id not in present.get((e.scene_id, e.im_id), ()))
    return false, len(present)


def visibility_summary(gts: Sequence[GtPose], records: Sequence[PoseRecord], estimates: Sequence[PoseEstimate],
                       threshold: float) -> dict:
    """The figures above as JSON-ready numbers (``t6d eval``'s summary.json)."""
    hit, n = recall_at_visibility(gts, records, threshold)
    fp, frames = false_positives(gts, estimates, threshold)
    return {"score_threshold": threshold, "recall_min_visib": RECALL_MIN_VISIB,
            "recall": hit / n if n else None, "recall_detected": hit, "recall_instances": n,
            "false_positives": fp, "frames": frames, "false_positives_per_frame": fp / frames if frames else None,
            "bins": [{"lo": r.lo, "hi": r.hi, "instances": r.instances, "detected": r.detected,
                      "median_ray_mm": _finite(r.median_ray_mm), "median_lateral_mm": _finite(r.median_lateral_mm),
                      "median_rot_deg": _finite(r.median_rot_deg)} for r in visibility_table(gts, records, threshold)]}


def visibility_to_markdown(summary: dict) -> str:
    """:func:`visibility_summary` as GitHub Markdown."""
    t = summary["score_threshold"]
    head = (f"Detection at score >= {t:g}: recall {_pct(summary['recall'])} % on instances >= "
            f"{100 * summary['recall_min_visib']:.0f} % visible ({summary['recall_detected']} of "
            f"{summary['recall_instances']}); {summary['false_positives']} false positives in {summary['frames']} "
            f"frames ({_num(summary['false_positives_per_frame'], 2)} per frame, a class absent from its image)")
    lines = [head, "", "| visible | instances | detected | recall [%] | along the ray [mm] | across it [mm] | "
             "rotation [deg] |", "|---|---:|---:|---:|---:|---:|---:|"]
    for b in summary["bins"]:
        recall = b["detected"] / b["instances"] if b["instances"] else None
        lines.append(f"| {100 * b['lo']:.0f}-{100 * b['hi']:.0f} % | {b['instances']} | {b['detected']} | "
                     f"{_pct(recall)} | {_num(b['median_ray_mm'])} | {_num(b['median_lateral_mm'])} | "
                     f"{_num(b['median_rot_deg'])} |")
    return "\n".join(lines) + "\n"


def _medians(records: Sequence[PoseRecord]) -> tuple[float, float, float]:
    if not records:
        return math.nan, math.nan, math.nan
    ray = m_to_mm(np.abs(np.array([r.trans_ray for r in records], dtype=float)))
    lateral = m_to_mm(np.array([r.trans_lateral for r in records], dtype=float))
    rot = np.array([r.rot_err_deg for r in records], dtype=float)
    return tuple(float(np.nanmedian(a)) if np.isfinite(a).any() else math.nan for a in (ray, lateral, rot))


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _pct(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:.1f}"


def _num(x: float | None, digits: int = 1) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"
