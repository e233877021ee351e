"""The T6D-Direct network as an :class:`~t6d.estimators.base.Estimator` (one forward pass,
every object's class, box and pose ``T_cam_obj`` in the OpenCV camera frame, metres)."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from t6d.camera_transfer import scaled_intrinsics, transfer_pose, transfer_to_frame
from t6d.detection import Detection
from t6d.errors import T6DError
from t6d.estimators.base import Estimator, check_inputs
from t6d.zoom import ZoomConfig, crop_around

if TYPE_CHECKING:
    from t6d.models import T6DConfig


def zoom_crops_for(config: T6DConfig, zoom: ZoomConfig | bool = True) -> ZoomConfig:
    """The crops of the zoom-in pass of a model of ``config`` (``T6DConfig``): ``zoom`` itself, or
    (True) those the model was trained on (``config.zoom_crops``). ``T6DError`` for a model with
    no ``input_size`` or never trained on crops: it answers a crop with no pose."""
    if not config.input_size:
        raise T6DError("the zoom-in pass needs a model with an input_size (its crops are made at it)")
    if not config.zoom_crops:
        raise T6DError("the zoom-in pass (t6d+zoom) needs a model trained on zoom crops (t6d train with "
                       "zoom_probability > 0); this one was not (its config's zoom_crops is empty): use t6d")
    if zoom is not True:
        return zoom
    try:
        return ZoomConfig(**config.zoom_crops)
    except (TypeError, ValueError) as e:
        raise T6DError(f"the model's zoom_crops {config.zoom_crops} are not a t6d.zoom.ZoomConfig ({e})") from e


class T6DEstimator(Estimator):
    """The T6D-Direct network (any checkpoint of :mod:`t6d.checkpoint`).

    Args:
        model: a checkpoint path or an already built ``T6DDirect``.
        device: torch device.
        score_threshold: detections below this class probability are dropped.
        num_threads: torch intra-op threads (keep it low when a renderer shares the CPU);
            None leaves torch's setting alone.
        zoom: the zoom-in pass (``t6d.zoom``; True = the crops the model was trained on, its
            config's ``zoom_crops``; a ``ZoomConfig`` = other crops): the network run a second
            time, in one batch, on a crop around each detection resampled to its input (the
            object spanning ``zoom.share`` of it), each crop's pose taken in the crop's virtual
            camera and mapped back to the image's (``t6d.camera_transfer``); the score and box
            stay the first pass's. Needs a model with an ``input_size`` that was trained on crops
            (a ``T6DError`` otherwise: a network that never saw a crop answers it with no pose).
    """

    def __init__(self, model, device: str = "cpu", score_threshold: float = 0.5,
                 num_threads: int | None = 1, zoom: ZoomConfig | bool | None = None) -> None:
        import torch

        from t6d.checkpoint import load_model

        if num_threads is not None:
            torch.set_num_threads(int(num_threads))
        if isinstance(model, (str, os.PathLike)):
            model = load_model(model, device=device)
        self.model = model.to(device).eval()
        self.device = device
        self.score_threshold = float(score_threshold)
        self.zoom = zoom_crops_for(self.model.config, zoom) if zoom else None

    def estimate(self, rgb, depth, K) -> list[Detection]:
        """Detections of the network; for an image of another camera than its training one
        (another ``K``, or another size) each pose is transferred to ``K``
        (:func:`t6d.camera_transfer.transfer_to_frame`, the two compared at the network's input):
        the wrist camera, a virtual camera."""
        import torch

        check_inputs(rgb, depth, K)
        with torch.inference_mode():
            (dets,) = self.model.predict(np.ascontiguousarray(rgb, dtype=np.uint8), self.score_threshold)
        cfg = self.model.config
        size = np.asarray(rgb).shape[:2]
        dets = [Detection(d.obj_id, d.score, transfer_to_frame(d.T_cam_obj, cfg.camera_matrix, cfg.camera_image_size, K,
                                                                size, cfg.input_size), d.box_xyxy) for d in dets]
        return self._zoom_in(rgb, K, dets) if self.zoom is not None and dets else dets

    def _zoom_in(self, rgb: np.ndarray, K: np.ndarray, dets: list[Detection]) -> list[Detection]:
        """The second pass (``zoom``): each detection's pose from the crop around its box, when the
        crop's pass finds its class there (the first pass's pose otherwise)."""
        import torch

        cfg = self.model.config
        size = tuple(cfg.input_size)
        K_net = scaled_intrinsics(cfg.camera_matrix, cfg.camera_image_size, size)  # the network's camera at its input
        crops = [crop_around(d.box_xyxy, K, size, self.zoom) for d in dets]
        batch = torch.from_numpy(np.stack([c.image(rgb) for c in crops])).permute(0, 3, 1, 2).float() / 255.0
        with torch.inference_mode():
            second = self.model.predict(batch, score_threshold=0.0)
        out = []
        for d, crop, found in zip(dets, crops, second):
            same = [e for e in found if e.obj_id == d.obj_id]  # most confident first
            pose = transfer_pose(same[0].T_cam_obj, K_net, crop.K) if same else d.T_cam_obj
            out.append(Detection(d.obj_id, d.score, pose, d.box_xyxy))
        return out

    def close(self) -> None:
        self.model = None
