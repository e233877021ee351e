"""The T6D-Direct network as an :class:`~t6d.estimators.base.Estimator` (one forward pass,
every object's class, box and pose ``T_cam_obj`` in the OpenCV camera frame, metres)."""

from __future__ import annotations

import os

import numpy as np

from t6d.camera_transfer import transfer_pose
from t6d.detection import Detection
from t6d.estimators.base import Estimator, check_inputs


class T6DEstimator(Estimator):
    """The T6D-Direct network (any checkpoint of :mod:`t6d.checkpoint`).

    Args:
        model: a checkpoint path or an already built ``T6DDirect``.
        device: torch device.
        score_threshold: detections below this class probability are dropped.
        num_threads: torch intra-op threads (keep it low when a renderer shares the CPU);
            None leaves torch's setting alone.
    """

    def __init__(self, model, device: str = "cpu", score_threshold: float = 0.5,
                 num_threads: int | None = 1) -> None:
        import torch

        from t6d.checkpoint import load_model

        if num_threads is not None:
            torch.set_num_threads(int(num_threads))
        if isinstance(model, (str, os.PathLike)):
            model = load_model(model, device=device)
        self.model = model.to(device).eval()
        self.device = device
        self.score_threshold = float(score_threshold)

    def estimate(self, rgb, depth, K) -> list[Detection]:
        """Detections of the network; for an image of another camera than its training one
        (``K`` != ``T6DConfig.camera_matrix``) each pose is transferred to ``K``
        (:func:`t6d.camera_transfer.transfer_pose`): the wrist camera, a virtual camera."""
        import torch

        check_inputs(rgb, depth, K)
        with torch.inference_mode():
            (dets,) = self.model.predict(np.ascontiguousarray(rgb, dtype=np.uint8), self.score_threshold)
        K_net = self.model.config.camera_matrix
        return [Detection(d.obj_id, d.score, transfer_pose(d.T_cam_obj, K_net, K), d.box_xyxy) for d in dets]

    def close(self) -> None:
        self.model = None
