"""Pose evaluation as the YCB-Video papers report it: records, the PoseCNN protocol for picking a
prediction, the per-object table of the paper's Table 1 (Markdown and CSV), and BOP results files.

Flow: ground-truth instances (``GtPose``) and predictions (``PoseEstimate``) -> ``select_posecnn``
-> ``evaluate_poses`` -> one ``PoseRecord`` per ground-truth instance (inf errors for a miss) ->
``per_object_table`` -> ``table_to_markdown`` / ``table_to_csv``. ``save_bop_results`` writes the
same predictions for bop_toolkit's evaluation.

Poses are ``sim.pose.Pose`` named ``T_cam_obj`` (object model frame -> OpenCV camera frame).
Metres inside; millimetres only in BOP files, read and written by ``sim.bop_results``. Percentages only in the formatted tables. numpy and scipy only.
"""

from __future__ import annotations

import csv
import io
import logging
import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.bop_results import read_bop19_results, write_bop19_results
from sim.units import m_to_mm
from sim.pose import Pose
from sim.ycbv import YCBV_NAMES
from t6d import metrics
from t6d.detection import best_scoring

log = logging.getLogger(__name__)

# BOP ycbv object ids -> YCB-Video class names (the order of the YCB-Video classes.txt).
YCBV_OBJECT_NAMES: dict[int, str] = {i + 1: name for i, name in enumerate(YCBV_NAMES)}



@dataclass(frozen=True)
class GtPose:
    """One ground-truth object instance in one image; ``T_cam_obj`` with t in [m];
    ``visib_fract``: the visible fraction of its silhouette (BOP ``scene_gt_info.json``), NaN
    when the split does not say."""

    scene_id: int
    im_id: int
    obj_id: int
    T_cam_obj: Pose
    visib_fract: float = math.nan


@dataclass(frozen=True)
class PoseEstimate:
    """One predicted object pose: a row of a BOP results file, with t in [m].

    ``time`` is the wall time [s] to estimate all poses of the image (BOP asks for the same
    value on every row of an image), or -1 if unknown.
    """

    scene_id: int
    im_id: int
    obj_id: int
    score: float
    T_cam_obj: Pose
    time: float = -1.0

    @classmethod
    def from_detection(
        cls, detection, scene_id: int, im_id: int, time: float = -1.0
    ) -> PoseEstimate:
        """From an estimator's detection: anything with ``obj_id``, ``score``, ``T_cam_obj``."""
        return cls(scene_id, im_id, int(detection.obj_id), float(detection.score),
                   detection.T_cam_obj, time)


@dataclass(frozen=True)
class PoseRecord:
    """Errors of the estimate picked for one ground-truth instance; inf errors for a miss.

    ``add``, ``adds`` and ``trans_err`` in [m], ``rot_err_deg`` in [deg]; ``trans_ray`` (signed,
    along the camera ray through the true origin, > 0 = too far) and ``trans_lateral`` (across
    it) [m] split ``trans_err`` (``t6d.metrics.translation_error_split``; NaN when not given);
    ``score`` is NaN for a miss.
    """

    scene_id: int
    im_id: int
    obj_id: int
    score: float
    add: float
    adds: float
    rot_err_deg: float
    trans_err: float
    trans_ray: float = math.nan
    trans_lateral: float = math.nan

    @property
    def detected(self) -> bool:
        return math.isfinite(self.add)

    @property
    def trans_err_mm(self) -> float:
        return float(m_to_mm(self.trans_err))  # for reports

    def add_or_adds(self, symmetric: bool) -> float:
        """ADD(-S) [m]: ADD-S for a symmetric object, ADD otherwise."""
        return self.adds if symmetric else self.add

    @classmethod
    def miss(cls, gt: GtPose) -> PoseRecord:
        inf = math.inf
        return cls(gt.scene_id, gt.im_id, gt.obj_id, math.nan, inf, inf, inf, inf, inf, inf)


def select_posecnn(
    gts: Iterable[GtPose], estimates: Iterable[PoseEstimate]
) -> list[tuple[GtPose, PoseEstimate | None]]:
    """Pair every ground-truth instance with a prediction, as PoseCNN's evaluation does.

    For each ground-truth object in an image, the highest-scoring estimate of that object id in
    the same image (``t6d.detection.best_scoring``: the first one on equal scores, a NaN score
    below every number); ``None`` when there is none, which the
    metrics count as a miss (YCB-Video toolbox evaluate_poses_keyframe.m: no roi of the class ->
    ``inf`` errors). Two ground-truth instances of one id in one image (never in YCB-Video) both
    get that id's best estimate.

    Returns:
        One ``(gt, estimate or None)`` pair per ground-truth instance, in the order of ``gts``.
    """
    by_key: dict[tuple[int, int, int], list[PoseEstimate]] = defaultdict(list)
    for est in estimates:
        by_key[(est.scene_id, est.im_id, est.obj_id)].append(est)
    best = {key: best_scoring(group) for key, group in by_key.items()}
    return [(gt, best.get((gt.scene_id, gt.im_id, gt.obj_id))) for gt in gts]


def evaluate_poses(
    gts: Iterable[GtPose],
    estimates: Iterable[PoseEstimate],
    model_points: Mapping[int, np.ndarray],
) -> list[PoseRecord]:
    """One ``PoseRecord`` per ground-truth instance, predictions picked by ``select_posecnn``.

    Args:
        gts: ground-truth instances.
        estimates: predictions of any number of images.
        model_points: obj_id -> (N, 3) model points in the object frame [m].

    A picked estimate whose rotation or translation is not finite (NaN or inf) counts as a
    miss, with one warning naming the image and object (scipy's KD-tree in ADD-S would raise).

    Raises:
        ValueError: a ground-truth object has no model points.
    """
    records = []
    for gt, est in select_posecnn(gts, estimates):
        if gt.obj_id not in model_points:
            raise ValueError(
                f"No model points for obj_id {gt.obj_id}; available: {sorted(model_points)}"
            )
        if est is None:
            records.append(PoseRecord.miss(gt))
            continue
        pts = model_points[gt.obj_id]
        R_est, t_est = est.T_cam_obj.R, est.T_cam_obj.t
        if not (np.all(np.isfinite(R_est)) and np.all(np.isfinite(t_est))):
            log.warning("scene %d image %d obj_id %d: estimated pose is not finite (R %s, t %s); "
                        "counted as a miss", gt.scene_id, gt.im_id, gt.obj_id,
                        R_est.reshape(-1).tolist(), t_est.tolist())
            records.append(PoseRecord.miss(gt))
            continue
        errs = metrics.PoseErrors.between(est.T_cam_obj, gt.T_cam_obj, pts)
        records.append(PoseRecord(scene_id=gt.scene_id, im_id=gt.im_id, obj_id=gt.obj_id, score=float(est.score),
                                  add=errs.add, adds=errs.adds, rot_err_deg=errs.rot_err_deg,
                                  trans_err=errs.trans_err, trans_ray=errs.trans_ray,
                                  trans_lateral=errs.trans_lateral))
    return records


@dataclass(frozen=True)
class TableRow:
    """One row of the per-object table; metric values are fractions in [0, 1].

    ``obj_id`` is None for the MEAN row; ``acc_add_s_01d`` is NaN when no diameter was given.
    """

    name: str
    obj_id: int | None
    n_instances: int
    auc_adds: float
    auc_add_s: float
    acc_add_s_01d: float


def display_name(obj_id: int, symmetric: bool, names: Mapping[int, str] | None = None) -> str:
    """Table 1's object label: the YCB name without its number, ``*`` marking a symmetric one."""
    names = YCBV_OBJECT_NAMES if names is None else names
    if obj_id in names:
        name = names[obj_id]
        head, _, tail = name.partition("_")
        name = tail if head.isdigit() and tail else name
    else:
        name = f"obj_{obj_id:06d}"
    return name + ("*" if symmetric else "")


def per_object_table(
    records: Sequence[PoseRecord],
    diameters: Mapping[int, float] | None = None,
    symmetric_ids: Iterable[int] = metrics.POSECNN_SYMMETRIC_OBJ_IDS,
    names: Mapping[int, str] | None = None,
    include_all: bool = False,
) -> list[TableRow]:
    """Per-object AUC of ADD-S, AUC of ADD(-S) and ADD(-S) 0.1d accuracy, then a MEAN row.

    AUCs are ``metrics.vocap_auc`` over each object's instances (misses included as failures).
    MEAN is the unweighted mean of the object rows, as the paper's T6D-Direct column (86.2 /
    74.6); PoseCNN's own 75.9 / 61.3 in that table pool all instances instead, which the
    optional ALL row does (the toolbox's "All 21 objects").

    Args:
        records: one per ground-truth instance (``evaluate_poses``).
        diameters: obj_id -> model diameter [m] for the 0.1d accuracy; None leaves it NaN.
        symmetric_ids: object ids scored with ADD-S inside ADD(-S); PoseCNN's five by default,
            ``metrics.BOP_YCBV_SYMMETRIC_OBJ_IDS`` for BOP's set.
        names: obj_id -> name; the YCB-Video names by default.
        include_all: append an ALL row, the metrics over all instances pooled.

    Returns:
        Rows in ascending obj_id, then the MEAN row, then the ALL row if asked for.

    Raises:
        ValueError: no records, or ``diameters`` lacks an object that has records.
    """
    if not records:
        raise ValueError("per_object_table needs at least one record, found none")
    symmetric_ids = frozenset(symmetric_ids)
    if diameters is not None:
        missing = sorted({r.obj_id for r in records} - set(diameters))
        if missing:
            raise ValueError(
                f"No diameter for obj_id {missing[0]}; available: {sorted(diameters)}"
            )
    rows = [
        _row(display_name(obj_id, obj_id in symmetric_ids, names), obj_id,
             [r for r in records if r.obj_id == obj_id], diameters, symmetric_ids)
        for obj_id in sorted({r.obj_id for r in records})
    ]
    object_rows = list(rows)
    rows.append(
        TableRow(
            name="MEAN",
            obj_id=None,
            n_instances=sum(r.n_instances for r in object_rows),
            auc_adds=float(np.mean([r.auc_adds for r in object_rows])),
            auc_add_s=float(np.mean([r.auc_add_s for r in object_rows])),
            acc_add_s_01d=float(np.mean([r.acc_add_s_01d for r in object_rows])),
        )
    )
    if include_all:
        rows.append(_row("ALL", None, list(records), diameters, symmetric_ids))
    return rows


def _row(
    name: str,
    obj_id: int | None,
    records: Sequence[PoseRecord],
    diameters: Mapping[int, float] | None,
    symmetric_ids: frozenset[int],
) -> TableRow:
    """The metrics over ``records``, each scored with its own object's symmetry and diameter."""
    err_adds = [r.adds for r in records]
    err_add_s = [r.add_or_adds(r.obj_id in symmetric_ids) for r in records]
    if diameters is None:
        acc = math.nan
    else:
        acc = metrics.accuracy_below(err_add_s, [0.1 * diameters[r.obj_id] for r in records])
    return TableRow(
        name=name,
        obj_id=obj_id,
        n_instances=len(records),
        auc_adds=metrics.vocap_auc(err_adds),
        auc_add_s=metrics.vocap_auc(err_add_s),
        acc_add_s_01d=acc,
    )


def median_errors(records: Sequence[PoseRecord]) -> dict:
    """Per object (obj_id, ascending) and over all records (``"all"``), the median errors of the
    detected instances (``t6d.metrics.median_pose_errors``): ``with_pose`` (detected), of
    ``instances``; ``median_ray_mm`` (|error along the camera ray|) and ``median_lateral_mm``
    [mm], ``median_rot_err_deg`` [deg], None when nothing was detected."""
    def medians(rs):
        return {"instances": len(rs), **metrics.median_pose_errors(m_to_mm(np.array([r.trans_ray for r in rs])),
                                                                   m_to_mm(np.array([r.trans_lateral for r in rs])),
                                                                   [r.rot_err_deg for r in rs])}

    table = {obj_id: medians([r for r in records if r.obj_id == obj_id]) for obj_id in sorted({r.obj_id for r in records})}
    return {**table, "all": medians(list(records))}


def median_errors_to_markdown(table: Mapping, symmetric_ids: Iterable[int] = metrics.POSECNN_SYMMETRIC_OBJ_IDS,
                              names: Mapping[int, str] | None = None) -> str:
    """:func:`median_errors` as GitHub Markdown, one decimal (mm, deg)."""
    symmetric_ids = frozenset(symmetric_ids)
    lines = ["| Object | along the ray [mm] | across it [mm] | rotation [deg] | detected |", "|---|---:|---:|---:|---:|"]
    for key, m in table.items():
        name = "ALL" if key == "all" else display_name(key, key in symmetric_ids, names)
        cells = ["-" if m[k] is None else f"{m[k]:.1f}" for k in ("median_ray_mm", "median_lateral_mm", "median_rot_err_deg")]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {m['with_pose']} / {m['instances']} |")
    return "\n".join(lines) + "\n"


def _pct(x: float) -> str:
    """A fraction as a percentage with one decimal; '-' for NaN."""
    return "-" if math.isnan(x) else f"{100.0 * x:.1f}"  # Convert [0, 1] to [%].


TABLE_COLUMNS = ("Object", "AUC of ADD-S", "AUC of ADD(-S)", "ADD(-S) 0.1d", "N")


def table_to_markdown(rows: Sequence[TableRow]) -> str:
    """The table as GitHub Markdown, values in percent with one decimal."""
    lines = [
        "| " + " | ".join(TABLE_COLUMNS) + " |",
        "|" + "---|" + "---:|" * (len(TABLE_COLUMNS) - 1),
    ]
    for r in rows:
        cells = [r.name, _pct(r.auc_adds), _pct(r.auc_add_s), _pct(r.acc_add_s_01d)]
        lines.append("| " + " | ".join([*cells, str(r.n_instances)]) + " |")
    return "\n".join(lines) + "\n"


TABLE_CSV_HEADER = ("obj_id", "object", "n_instances", "auc_adds_pct", "auc_add_s_pct",
                    "add_s_01d_pct")


def table_to_csv(rows: Sequence[TableRow]) -> str:
    """The table as CSV, values in percent with one decimal; empty obj_id on the MEAN row."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(TABLE_CSV_HEADER)
    for r in rows:
        writer.writerow([
            "" if r.obj_id is None else r.obj_id, r.name, r.n_instances,
            _pct(r.auc_adds), _pct(r.auc_add_s), _pct(r.acc_add_s_01d),
        ])
    return buf.getvalue()


def save_bop_results(path: str | Path, estimates: Iterable[PoseEstimate]) -> None:
    """Write estimates as a BOP19 results CSV that bop_toolkit can score
    (:func:`sim.bop_results.write_bop19_results`: t in [mm], time [s] or -1)."""
    write_bop19_results(path, estimates)


def load_bop_results(path: str | Path) -> list[PoseEstimate]:
    """Read a BOP19 results CSV (:func:`sim.bop_results.read_bop19_results`) into estimates [m].

    Raises:
        ValueError: naming the first line that does not parse (fields, numbers, R/t counts).
    """
    rows, problems = read_bop19_results(path)
    if problems:
        raise ValueError(f"{path}: {problems[0]}" + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""))
    return [PoseEstimate(r.scene_id, r.im_id, r.obj_id, r.score, r.T_cam_obj, r.time) for r in rows]
