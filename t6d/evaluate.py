"""Evaluate pose estimates on a BOP split as the paper does (YCB-Video protocol).

Predictions are picked by PoseCNN's protocol (per ground-truth object, the highest-scoring
detection of its class in the image; none is a miss), scored with ADD-S and ADD(-S), and
summarised per object as AUC (VOCap, 0.1 m) and ADD(-S) accuracy at 0.1 x diameter.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import DataLoader

from t6d.camera_transfer import transfer_to_frame
from t6d.dataset import BopPoseDataset, collate
from t6d.metrics import POSECNN_SYMMETRIC_OBJ_IDS
from t6d.models.t6d_direct import T6DDirect
from t6d.pose_table import (GtPose, PoseEstimate, PoseRecord, TableRow, evaluate_poses, per_object_table,
                            select_posecnn)
from t6d.zoom import ZoomConfig
from sim.pose import Pose


@dataclass
class EvalResult:
    records: list[PoseRecord]  # one per ground-truth instance, in the order of ``gts``
    estimates: list[PoseEstimate]
    rows: list[TableRow]
    seconds_per_image: float  # mean wall time of the forward pass and post-processing [s]
    gts: list[GtPose] = dataclasses.field(default_factory=list)

    @property
    def mean(self) -> TableRow:
        return next(r for r in self.rows if r.name == "MEAN")


def ground_truth(dataset: BopPoseDataset) -> list[GtPose]:
    """The annotated objects the dataset keeps (its classes, its visibility filter)."""
    gts = []
    for item in dataset.items:
        visib = item.visib if item.visib is not None else np.full(len(item.labels), np.nan)
        for label, R, t, v in zip(item.labels, item.R, item.t, visib):
            gts.append(GtPose(item.scene_id, item.im_id, dataset.obj_ids[int(label)], Pose(R, t), float(v)))
    return gts


def summarise(gts: list[GtPose], estimates: Iterable[PoseEstimate], model_points: dict[int, np.ndarray],
              diameters: dict[int, float], symmetric_ids=POSECNN_SYMMETRIC_OBJ_IDS) -> tuple[list[PoseRecord], list[TableRow]]:
    records = evaluate_poses(gts, list(estimates), model_points)
    return records, per_object_table(records, diameters, symmetric_ids=symmetric_ids)


@torch.inference_mode()
def predict_dataset(model: T6DDirect, dataset: BopPoseDataset, score_threshold: float = 0.1,
                    batch_size: int = 1, workers: int = 0) -> tuple[list[PoseEstimate], float]:
    """Run the model over every image; returns the estimates (each pose in its image's camera,
    ``t6d.camera_transfer.transfer_to_frame``: unchanged for the training camera's images) and
    the mean seconds per image."""
    model.eval()
    device = next(model.parameters()).device
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=workers, collate_fn=collate,
                        generator=torch.Generator())  # leave the global RNG (dropout's) untouched
    cfg = model.config
    K_of = {(item.scene_id, item.im_id): item.K for item in dataset.items}
    estimates, seconds, images = [], 0.0, 0
    for x, _, keys in loader:
        x = x.to(device)
        start = time.perf_counter()
        detections = model.postprocess(model(x), [dataset.image_size] * len(keys), score_threshold)
        if device.type == "cuda":
            torch.cuda.synchronize()
        elapsed = time.perf_counter() - start
        seconds += elapsed
        images += len(keys)
        for (scene_id, im_id), dets in zip(keys, detections):
            # an image of another camera than the training one (a wrist camera): its pose in that camera
            dets = [dataclasses.replace(d, T_cam_obj=transfer_to_frame(d.T_cam_obj, cfg.camera_matrix,
                                                                       cfg.camera_image_size, K_of[(scene_id, im_id)],
                                                                       dataset.image_size, cfg.input_size))
                    for d in dets]
            estimates += [PoseEstimate.from_detection(d, scene_id, im_id, elapsed / len(keys)) for d in dets]
    return estimates, seconds / max(images, 1)


def estimate_dataset(estimator, dataset: BopPoseDataset) -> tuple[list[PoseEstimate], float]:
    """Run an :class:`~t6d.estimators.base.Estimator` over every image of the split at its file
    size (RGB only, no depth; each image's own ``K``), as the benchmark calls it; returns the
    estimates and the mean seconds per image (the whole ``estimate`` call)."""
    estimates, seconds = [], 0.0
    for index, item in enumerate(dataset.items):
        rgb = dataset.rgb(index)
        start = time.perf_counter()
        detections = estimator.estimate(rgb, None, item.K)
        elapsed = time.perf_counter() - start
        seconds += elapsed
        estimates += [PoseEstimate.from_detection(d, item.scene_id, item.im_id, elapsed) for d in detections]
    return estimates, seconds / max(len(dataset.items), 1)


@dataclass(frozen=True)
class ScoreThreshold:
    """A class-probability threshold and what it keeps on the held-out sets it was chosen on."""

    threshold: float  # a multiple of the search step
    kept: int  # instances whose best detection of their class scores >= threshold
    instances: int
    false_kept: int  # detections of a class absent from their image scoring >= threshold
    false_total: int  # all such detections in the estimates given

    def describe(self) -> str:
        return (f"{self.threshold:g}: the right class kept for {self.kept} of {self.instances} held-out instances, "
                f"{self.false_kept} of {self.false_total} detections of an absent class admitted")


def _right_and_false_scores(gts: list[GtPose], estimates: Iterable[PoseEstimate]) -> tuple[np.ndarray, np.ndarray]:
    """Per instance, the score of the protocol's pick (:func:`t6d.pose_table.select_posecnn`; 0
    when there is none or its score is not a number), and the scores of the detections whose
    class is not in their image."""
    estimates = list(estimates)
    present: dict[tuple[int, int], set[int]] = {}
    for g in gts:
        present.setdefault((g.scene_id, g.im_id), set()).add(g.obj_id)
    false = [float(e.score) for e in estimates if e.obj_id not in present.get((e.scene_id, e.im_id), ())]
    right = [float(e.score) if e is not None and np.isfinite(e.score) else 0.0 for _, e in select_posecnn(gts, estimates)]
    return np.sort(np.asarray(right, dtype=float)), np.sort(np.asarray(false, dtype=float))


def detection_score_threshold(sets: Iterable[tuple[list[GtPose], Iterable[PoseEstimate]]],
                              step: float = 0.001) -> ScoreThreshold:
    """The class-probability threshold that keeps the most right detections net of false ones.

    Over held-out ``sets`` (each its ground truth and its estimates from a threshold of 0; a set
    is its own images, so two sets may reuse scene and image ids), ``t`` maximises the instances
    whose best detection of their class scores >= t (the protocol's pick) minus the detections
    of a class absent from their image that score >= t. A kept right detection is a grasp the
    robot can plan; a false one is a grasp of the wrong object or a phantom obstacle; they weigh
    alike. ``t`` runs over the multiples of ``step`` in (0, 1); of the first run of maximising
    values the middle is taken (on single-object images alone the count is flat from the highest
    false score to the lowest right one, and the middle keeps clear of both).

    Raises ValueError when the sets hold no instance."""
    grid = np.arange(1, int(round(1.0 / step))) * step
    kept = np.zeros(grid.size, dtype=np.int64)
    false_kept = np.zeros(grid.size, dtype=np.int64)
    instances = false_total = 0
    for gts, estimates in sets:
        right, false = _right_and_false_scores(gts, estimates)
        # counts >= t, robust to a score sitting on a grid value up to float rounding
        k = right.size - np.searchsorted(right, grid - 1e-9, side="left")
        f = false.size - np.searchsorted(false, grid - 1e-9, side="left")
        kept += k
        false_kept += f
        instances += right.size
        false_total += false.size
    if instances == 0:
        raise ValueError("no held-out instance to choose a score threshold on")
    net = kept - false_kept
    best = np.flatnonzero(net == net.max())
    gaps = np.flatnonzero(np.diff(best) > 1)
    first_run = best[: gaps[0] + 1] if gaps.size else best
    i = int(first_run[(first_run.size - 1) // 2])
    return ScoreThreshold(threshold=round(float(grid[i]), 6), kept=int(kept[i]), instances=instances,
                          false_kept=int(false_kept[i]), false_total=false_total)


def evaluate_model(model: T6DDirect, dataset: BopPoseDataset, model_points: dict[int, np.ndarray],
                   diameters: dict[int, float], score_threshold: float = 0.1, batch_size: int = 1,
                   symmetric_ids=POSECNN_SYMMETRIC_OBJ_IDS, zoom: ZoomConfig | bool | None = None) -> EvalResult:
    """``zoom``: with the zoom-in pass (True: the crops the model was trained on), through the
    estimator (:class:`T6DEstimator`, the benchmark's path, one image at a time at its file size;
    ``batch_size`` unused)."""
    if zoom:
        from t6d.estimators.network import T6DEstimator

        estimator = T6DEstimator(model, device=str(next(model.parameters()).device), score_threshold=score_threshold,
                                 num_threads=None, zoom=zoom)
        estimates, spi = estimate_dataset(estimator, dataset)
    else:
        estimates, spi = predict_dataset(model, dataset, score_threshold, batch_size)
    gts = ground_truth(dataset)
    records, rows = summarise(gts, estimates, model_points, diameters, symmetric_ids)
    return EvalResult(records, estimates, rows, spi, gts)
