"""Evaluate pose estimates on a BOP split as the paper does (YCB-Video protocol).

Predictions are picked by PoseCNN's protocol (per ground-truth object, the highest-scoring
detection of its class in the image; none is a miss), scored with ADD-S and ADD(-S), and
summarised per object as AUC (VOCap, 0.1 m) and ADD(-S) accuracy at 0.1 x diameter.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import DataLoader

from t6d.dataset import BopPoseDataset, collate
from t6d.metrics import POSECNN_SYMMETRIC_OBJ_IDS
from t6d.models.t6d_direct import T6DDirect
from t6d.pose_table import GtPose, PoseEstimate, PoseRecord, TableRow, evaluate_poses, per_object_table
from t6d.zoom import ZoomConfig
from sim.pose import Pose


@dataclass
class EvalResult:
    records: list[PoseRecord]
    estimates: list[PoseEstimate]
    rows: list[TableRow]
    seconds_per_image: float  # mean wall time of the forward pass and post-processing [s]

    @property
    def mean(self) -> TableRow:
        return next(r for r in self.rows if r.name == "MEAN")


def ground_truth(dataset: BopPoseDataset) -> list[GtPose]:
    """The annotated objects the dataset keeps (its classes, its visibility filter)."""
    gts = []
    for item in dataset.items:
        for label, R, t in zip(item.labels, item.R, item.t):
            gts.append(GtPose(item.scene_id, item.im_id, dataset.obj_ids[int(label)], Pose(R, t)))
    return gts


def summarise(gts: list[GtPose], estimates: Iterable[PoseEstimate], model_points: dict[int, np.ndarray],
              diameters: dict[int, float], symmetric_ids=POSECNN_SYMMETRIC_OBJ_IDS) -> tuple[list[PoseRecord], list[TableRow]]:
    records = evaluate_poses(gts, list(estimates), model_points)
    return records, per_object_table(records, diameters, symmetric_ids=symmetric_ids)


@torch.inference_mode()
def predict_dataset(model: T6DDirect, dataset: BopPoseDataset, score_threshold: float = 0.1,
                    batch_size: int = 1, workers: int = 0) -> tuple[list[PoseEstimate], float]:
    """Run the model over every image; returns the estimates and the mean seconds per image."""
    model.eval()
    device = next(model.parameters()).device
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=workers, collate_fn=collate,
                        generator=torch.Generator())  # leave the global RNG (dropout's) untouched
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


def recall_score_threshold(gts: list[GtPose], estimates: Iterable[PoseEstimate], recall: float = 0.95) -> float:
    """The largest class-probability threshold that still keeps a detection of the right class
    for at least ``recall`` of the ground-truth instances (the protocol's pick: the best-scoring
    detection of the instance's class in its image). Estimates should come from a threshold of
    0 (``predict_dataset(..., score_threshold=0.0)``). Rounded down to 0.001; 0 when there are
    no instances."""
    if not 0.0 < recall <= 1.0:
        raise ValueError(f"recall must be in (0, 1], found {recall}")
    best: dict[tuple[int, int, int], float] = {}
    for e in estimates:
        key = (e.scene_id, e.im_id, e.obj_id)
        best[key] = max(best.get(key, 0.0), float(e.score))
    top = np.sort([best.get((g.scene_id, g.im_id, g.obj_id), 0.0) for g in gts])[::-1]  # best first
    if top.size == 0:
        return 0.0
    kept = int(np.ceil(recall * top.size))  # this many instances must stay detected
    return float(np.floor(top[kept - 1] * 1000) / 1000)


def absent_class_score_ceiling(gts: list[GtPose], estimates: Iterable[PoseEstimate]) -> float:
    """The lowest threshold (a multiple of 0.001) above the best score of every detection whose
    class is not in its image: ``score >= ceiling`` keeps none of these false detections on this
    data. Estimates should come from a threshold of 0; 0 when there are none."""
    present: dict[tuple[int, int], set[int]] = {}
    for g in gts:
        present.setdefault((g.scene_id, g.im_id), set()).add(g.obj_id)
    worst = max((float(e.score) for e in estimates if e.obj_id not in present.get((e.scene_id, e.im_id), ())),
                default=None)
    return 0.0 if worst is None else float((np.floor(worst * 1000) + 1) / 1000)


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
    records, rows = summarise(ground_truth(dataset), estimates, model_points, diameters, symmetric_ids)
    return EvalResult(records, estimates, rows, spi)
