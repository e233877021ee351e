"""Pose error metrics of the 6D pose literature: ADD, ADD-S, ADD(-S), rotation and translation
error, and the area under the accuracy-threshold curve exactly as the YCB-Video toolbox computes it.

Every pose metric takes its arguments in BOP's order, ``(R_est, t_est, R_gt, t_gt, pts)``
(bop_toolkit:bop_toolkit_lib/pose_error.py). A pose ``(R, t)`` maps model points into the camera
frame, ``x_cam = R @ x_obj + t``. Units are metres inside; degrees appear only in functions whose
names end in ``_deg``, and millimetres only where results are written for people or for BOP
files (``t6d.pose_table``).

This module imports numpy and scipy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sim.ycbv import BOP_SYMMETRIC_IDS as BOP_YCBV_SYMMETRIC_OBJ_IDS
from sim.ycbv import POSECNN_SYMMETRIC_IDS as POSECNN_SYMMETRIC_OBJ_IDS

# Objects evaluated with ADD-S inside ADD(-S), as BOP ycbv object ids: PoseCNN's five by
# default (the paper's Table 1), BOP's wider set as an option; both defined in sim.ycbv.
SYMMETRY_CONVENTIONS: dict[str, frozenset[int]] = {
    "posecnn": POSECNN_SYMMETRIC_OBJ_IDS,
    "bop": BOP_YCBV_SYMMETRIC_OBJ_IDS,
}

# The YCB-Video toolbox's AUC range: errors above 0.1 m count as failures.
AUC_MAX_THRESHOLD_M = 0.1


def symmetric_obj_ids(convention: str = "posecnn") -> frozenset[int]:
    """The ycbv object ids scored with ADD-S under ``convention`` ("posecnn" or "bop")."""
    if convention not in SYMMETRY_CONVENTIONS:
        raise ValueError(
            f"Unknown symmetry convention {convention!r}; valid: {sorted(SYMMETRY_CONVENTIONS)}"
        )
    return SYMMETRY_CONVENTIONS[convention]


def _check_pose(R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"Rotation must have shape (3, 3), found {R.shape}")
    if t.size != 3:
        raise ValueError(f"Translation must have 3 elements, found shape {t.shape}")
    return R, t.reshape(3)


def _check_pts(pts: np.ndarray) -> np.ndarray:
    pts = np.asarray(pts, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] == 0:
        raise ValueError(f"Model points must have shape (N, 3) with N >= 1, found {pts.shape}")
    return pts


def transform_pts(pts: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Apply ``x -> R @ x + t`` to every row.

    Args:
        pts: (N, 3) points [m].
        R: (3, 3) rotation matrix.
        t: (3,) or (3, 1) translation [m].

    Returns:
        (N, 3) transformed points [m].
    """
    R, t = _check_pose(R, t)
    return _check_pts(pts) @ R.T + t  # [N, 3]


def add(R_est, t_est, R_gt, t_gt, pts) -> float:
    """Average Distance of model points, ADD -- by Hinterstoisser et al. (ACCV 2012).

    ``mean_x || (R_gt x + t_gt) - (R_est x + t_est) ||`` over the model points ``x``.

    Args:
        R_est: (3, 3) estimated rotation matrix.
        t_est: (3,) estimated translation [m].
        R_gt: (3, 3) ground-truth rotation matrix.
        t_gt: (3,) ground-truth translation [m].
        pts: (N, 3) model points in the object frame [m].

    Returns:
        The error [m].
    """
    pts_est = transform_pts(pts, R_est, t_est)  # [N, 3]
    pts_gt = transform_pts(pts, R_gt, t_gt)  # [N, 3]
    return float(np.linalg.norm(pts_est - pts_gt, axis=1).mean())


def adds(R_est, t_est, R_gt, t_gt, pts) -> float:
    """Average closest-point Distance, ADD-S (ADI) -- by Hinterstoisser et al. (ACCV 2012).

    For every ground-truth-posed point, the distance to the nearest estimated-posed point,
    averaged over the ground-truth points; the same direction as the YCB-Video toolbox's ``adi``
    (``knnsearch(KDTreeSearcher(pts_est), pts_gt)`` in evaluate_poses_keyframe.m). Nearest
    neighbours come from a scipy ``cKDTree`` and are exact.

    Args:
        R_est: (3, 3) estimated rotation matrix.
        t_est: (3,) estimated translation [m].
        R_gt: (3, 3) ground-truth rotation matrix.
        t_gt: (3,) ground-truth translation [m].
        pts: (N, 3) model points in the object frame [m].

    Returns:
        The error [m]; never larger than ``add`` of the same arguments.
    """
    pts_est = transform_pts(pts, R_est, t_est)  # [N, 3]
    pts_gt = transform_pts(pts, R_gt, t_gt)  # [N, 3]
    nn_dists, _ = cKDTree(pts_est).query(pts_gt, k=1)  # [N]
    return float(nn_dists.mean())


def adds_bruteforce(R_est, t_est, R_gt, t_gt, pts, chunk: int = 256) -> float:
    """ADD-S by all-pairs distances: the reference that ``adds`` is tested and benchmarked against.

    Same arguments and result as ``adds``; O(N^2) time, O(chunk * N) memory.
    """
    pts_est = transform_pts(pts, R_est, t_est)  # [N, 3]
    pts_gt = transform_pts(pts, R_gt, t_gt)  # [N, 3]
    nn_dists = np.empty(len(pts_gt))
    for start in range(0, len(pts_gt), chunk):
        block = pts_gt[start : start + chunk]  # [C, 3]
        diff = block[:, None, :] - pts_est[None, :, :]  # [C, N, 3]
        nn_dists[start : start + chunk] = np.sqrt((diff**2).sum(axis=2)).min(axis=1)  # [C]
    return float(nn_dists.mean())


def add_or_adds(R_est, t_est, R_gt, t_gt, pts, symmetric: bool) -> float:
    """ADD(-S): ADD-S for symmetric objects, ADD otherwise (PoseCNN, RSS 2018). Error in [m]."""
    metric = adds if symmetric else add
    return metric(R_est, t_est, R_gt, t_gt, pts)


def rotation_error_deg(R_est, R_gt) -> float:
    """Angle of the relative rotation ``R_est R_gt^T`` [deg], in [0, 180].

    As ``re`` in bop_toolkit:bop_toolkit_lib/pose_error.py and the YCB-Video toolbox.

    Args:
        R_est: (3, 3) estimated rotation matrix.
        R_gt: (3, 3) ground-truth rotation matrix.
    """
    R_est, _ = _check_pose(R_est, np.zeros(3))
    R_gt, _ = _check_pose(R_gt, np.zeros(3))
    error_cos = 0.5 * (np.trace(R_est @ R_gt.T) - 1.0)
    # Avoid NaN from arccos when round-off pushes the cosine just outside [-1, 1].
    error_cos = min(1.0, max(-1.0, float(error_cos)))
    return float(np.degrees(np.arccos(error_cos)))  # Convert [rad] to [deg].


def translation_error(t_est, t_gt) -> float:
    """Euclidean distance ``|| t_gt - t_est ||`` between translations [m].

    Args:
        t_est: (3,) estimated translation [m].
        t_gt: (3,) ground-truth translation [m].
    """
    _, t_est = _check_pose(np.eye(3), t_est)
    _, t_gt = _check_pose(np.eye(3), t_gt)
    return float(np.linalg.norm(t_gt - t_est))


def translation_error_split(t_est, t_gt) -> tuple[float, float]:
    """The translation error split along and across the camera ray through the true position.

    The ray is the unit vector ``u = t_gt / ||t_gt||`` from the camera centre (the OpenCV camera
    frame's origin) to the object's true origin; RGB estimators err mostly along it (depth).

    Args:
        t_est: (3,) estimated translation [m], camera frame.
        t_gt: (3,) ground-truth translation [m], camera frame (not at the camera centre).

    Returns:
        ``(along, lateral)`` [m]: ``along = (t_est - t_gt) . u`` (signed: > 0 when the estimate
        is farther from the camera) and ``lateral = || (t_est - t_gt) - along u ||`` (>= 0).
    """
    _, t_est = _check_pose(np.eye(3), t_est)
    _, t_gt = _check_pose(np.eye(3), t_gt)
    norm = float(np.linalg.norm(t_gt))
    if norm == 0.0:
        raise ValueError("the true translation is at the camera centre: the camera ray is undefined")
    u = t_gt / norm
    delta = t_est - t_gt
    along = float(delta @ u)
    return along, float(np.linalg.norm(delta - along * u))


def rotation_error_axis_obj(R_est, R_gt) -> np.ndarray:
    """The unit axis of the rotation error in the *object* frame: the axis of ``R_gt^T R_est``
    (so ``R_est = R_gt exp(angle [axis]x)``: a turn of the object about its own ``axis``).

    Args:
        R_est: (3, 3) estimated rotation matrix.
        R_gt: (3, 3) ground-truth rotation matrix.

    Returns:
        (3,) unit vector in the object frame, sign fixed so that the rotation angle is in
        [0, 180] deg; all NaN when the rotations are equal (below 1e-9 rad: no axis).
    """
    from scipy.spatial.transform import Rotation

    R_est, _ = _check_pose(R_est, np.zeros(3))
    R_gt, _ = _check_pose(R_gt, np.zeros(3))
    rotvec = Rotation.from_matrix(R_gt.T @ R_est).as_rotvec()
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-9:
        return np.full(3, np.nan)
    return rotvec / angle


@dataclass(frozen=True)
class PoseErrors:
    """The errors of one estimated pose against its ground truth, computed in one place
    (:meth:`between`) for the benchmark's records, the task env's info and the evaluation tables.

    ``add``, ``adds`` and ``trans_err`` in [m], ``rot_err_deg`` in [deg]; the split of the
    translation error along / across the camera ray ``trans_ray`` (signed) / ``trans_lateral``
    [m] (:func:`translation_error_split`); ``rot_axis_obj`` the rotation error's unit axis in the
    object frame (:func:`rotation_error_axis_obj`; NaN when there is none); ``pad_err`` [m] the
    pose error at the gripper pads (ADD over the two pad centres of a grasp given in the object
    frame; NaN when no pads were given). A miss (no usable estimate) has every error equal to
    ``fill`` (inf for the AUCs, NaN for the env's info).
    """

    add: float
    adds: float
    rot_err_deg: float
    trans_err: float
    trans_ray: float = math.nan
    trans_lateral: float = math.nan
    rot_axis_obj: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    pad_err: float = math.nan

    @classmethod
    def between(cls, T_est, T_gt, pts: np.ndarray, pad_points: np.ndarray | None = None) -> PoseErrors:
        """Errors of ``T_est`` against ``T_gt`` (``sim.pose.Pose``, object in camera) on the
        model points ``pts`` (N, 3) [m]; ``pad_points``: (2, 3) pad centres of a grasp in the
        object frame [m] (``envs.world.GraspWorld.reference_grasp``), for ``pad_err``."""
        along, lateral = translation_error_split(T_est.t, T_gt.t)
        pad = math.nan if pad_points is None else add(T_est.R, T_est.t, T_gt.R, T_gt.t, pad_points)
        return cls(add=add(T_est.R, T_est.t, T_gt.R, T_gt.t, pts),
                   adds=adds(T_est.R, T_est.t, T_gt.R, T_gt.t, pts),
                   rot_err_deg=rotation_error_deg(T_est.R, T_gt.R),
                   trans_err=translation_error(T_est.t, T_gt.t), trans_ray=along, trans_lateral=lateral,
                   rot_axis_obj=tuple(float(v) for v in rotation_error_axis_obj(T_est.R, T_gt.R)), pad_err=pad)

    @classmethod
    def miss(cls, fill: float = math.inf) -> PoseErrors:
        return cls(fill, fill, fill, fill, fill, fill, (math.nan, math.nan, math.nan), fill)

    def add_or_adds(self, symmetric: bool) -> float:
        """ADD(-S) [m]: ADD-S for a symmetric object, ADD otherwise."""
        return self.adds if symmetric else self.add

    def as_info(self) -> dict:
        """The task env's ``info["errors"]``: ``add``, ``adds`` [m], ``rotation_error_deg`` [deg],
        ``translation_error``, ``translation_along_ray``, ``translation_lateral``, ``pad_error``
        [m], ``rotation_axis_obj`` (3 floats, object frame; None when there is no axis)."""
        return {"add": float(self.add), "adds": float(self.adds), "rotation_error_deg": float(self.rot_err_deg),
                "translation_error": float(self.trans_err), "translation_along_ray": float(self.trans_ray),
                "translation_lateral": float(self.trans_lateral), "pad_error": float(self.pad_err),
                "rotation_axis_obj": (None if not all(math.isfinite(v) for v in self.rot_axis_obj)
                                      else [float(v) for v in self.rot_axis_obj])}


def vocap_curve(
    errors, max_threshold: float = AUC_MAX_THRESHOLD_M
) -> tuple[np.ndarray, np.ndarray]:
    """The accuracy-threshold curve that ``vocap_auc`` integrates, as the YCB-Video toolbox.

    Steps 1-5 of ``vocap_auc``: ``mrec = [0, sorted finite errors, max_threshold]`` and
    ``mpre = [0, their accuracies rank / n, last accuracy]`` (running maximum from the start).
    Plot it with ``plt.step(mrec, mpre, where="pre")``: that is the step the AUC sums.

    Args:
        errors: (n,) per-instance errors [m], >= 0; a miss is ``inf`` or ``NaN``.
        max_threshold: upper end of the threshold range [m].

    Returns:
        ``(mrec, mpre)``, each (m + 2,) for m errors within range; ``([0, max], [0, 0])`` for none.

    Raises:
        ValueError: for no errors, or a negative one.
    """
    d = np.asarray(errors, dtype=np.float64).ravel()
    if d.size == 0:
        raise ValueError("vocap_auc needs at least one error (a miss is inf or NaN), found none")
    d = np.where(np.isnan(d), np.inf, d)  # A NaN error is a miss.
    if np.any(d < 0):
        raise ValueError(f"Errors must be >= 0, found min {d.min()}")
    d[d > max_threshold] = np.inf
    d = np.sort(d)
    accuracy = np.arange(1, d.size + 1) / d.size  # [n], rank / number of instances
    keep = np.isfinite(d)
    rec, prec = d[keep], accuracy[keep]
    if rec.size == 0:
        # The MATLAB code fails on prec(end) here; the Python ports return AUC 0.
        return np.array([0.0, max_threshold]), np.zeros(2)
    mrec = np.concatenate(([0.0], rec, [max_threshold]))
    mpre = np.concatenate(([0.0], prec, [prec[-1]]))
    return mrec, np.maximum.accumulate(mpre)


def vocap_auc(errors, max_threshold: float = AUC_MAX_THRESHOLD_M) -> float:
    """Area under the accuracy-threshold curve, as the YCB-Video toolbox's ``VOCap``.

    Port of yuxng/YCB_Video_toolbox plot_accuracy_keyframe.m (the ``D(D > max_distance) = inf``
    loop and ``function ap = VOCap(rec, prec)``), also ported to Python by DenseFusion, PVN3D and
    morefusion. Steps, for ``n`` instances:

    1. errors above ``max_threshold`` become inf (an error equal to it is kept);
    2. sort; the accuracy at rank ``k`` is ``k / n``, so every miss counts in ``n`` as a failure;
    3. keep the finite errors ``rec`` and their accuracies ``prec``;
    4. ``mrec = [0, rec, max_threshold]``, ``mpre = [0, prec, prec[-1]]``;
    5. running maximum of ``mpre`` from the start (a no-op for sorted errors; the toolbox changed
       PASCAL VOC's backward pass to this forward one);
    6. step integral ``sum((mrec[i] - mrec[i-1]) * mpre[i])`` over the indices ``i`` where
       ``mrec`` changes, divided by ``max_threshold`` (the toolbox's ``* 10``).

    The step takes each interval's height from its right end, the first instance of a tie, so it
    is not the exact area under the empirical curve: ``[0.05, miss]`` scores 0.5, not 0.25, and a
    single error of exactly ``max_threshold`` scores 1.0. Those are the published numbers' rules.

    Args:
        errors: (n,) per-instance errors [m], >= 0; a miss is ``inf`` or ``NaN``.
        max_threshold: upper end of the threshold range [m].

    Returns:
        AUC in [0, 1] (the papers print 100 times it); 0.0 when no error is within the range.

    Raises:
        ValueError: for no errors, or a negative one.
    """
    mrec, mpre = vocap_curve(errors, max_threshold)
    i = np.flatnonzero(mrec[1:] != mrec[:-1]) + 1
    return float(np.sum((mrec[i] - mrec[i - 1]) * mpre[i]) / max_threshold)


def accuracy_below(errors, thresholds) -> float:
    """Fraction of instances whose error is strictly below its threshold; misses (inf/NaN) fail.

    With ``thresholds = 0.1 * diameter`` per instance this is the "ADD(-S) 0.1d" accuracy.

    Args:
        errors: (n,) per-instance errors [m].
        thresholds: scalar or (n,) thresholds [m].
    """
    errors = np.asarray(errors, dtype=np.float64).ravel()
    if errors.size == 0:
        raise ValueError("accuracy_below needs at least one error, found none")
    thresholds = np.broadcast_to(np.asarray(thresholds, dtype=np.float64), errors.shape)
    return float(np.mean(errors < thresholds))  # NaN < th is False: a miss fails.


def finite_magnitudes(values) -> list[float]:
    """|v| of the values that are finite numbers: None, NaN and inf (a miss, or a record without
    that field) are left out. What :func:`median_pose_errors` takes the medians of."""
    return [abs(float(v)) for v in values if v is not None and math.isfinite(float(v))]


def median_pose_errors(along_ray_mm, lateral_mm, rot_deg) -> dict:
    """The median pose errors of a set of estimates, over those that have a pose.

    Args:
        along_ray_mm: per estimate, the translation error along the camera ray (signed, as
            :func:`translation_error_split` gives it, in [mm]); its magnitude counts.
        lateral_mm: per estimate, the error across the ray [mm].
        rot_deg: per estimate, the rotation error [deg] (:func:`rotation_error_deg`: geodesic,
            not reduced by the object's symmetries).
        A value that is None, NaN or inf (a miss, or a record without that field) is left out.

    Returns:
        ``median_ray_mm`` (median |along_ray_mm|), ``median_lateral_mm``, ``median_rot_err_deg``,
        each None when no value is finite; ``with_pose``: how many rotation errors are finite.
    """
    def median(values: list[float]) -> float | None:
        return float(np.median(values)) if values else None

    ray, lateral, rot = finite_magnitudes(along_ray_mm), finite_magnitudes(lateral_mm), finite_magnitudes(rot_deg)
    return {"with_pose": len(rot), "median_ray_mm": median(ray), "median_lateral_mm": median(lateral),
            "median_rot_err_deg": median(rot)}
