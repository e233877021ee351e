"""The zoom-in pass's virtual camera: a crop around a detection, resampled to the network's input,
is the image of a camera with other intrinsics (same centre, same axes), so the network's pose
of it maps back to the real camera exactly (:func:`t6d.camera_transfer.transfer_pose`), as
CosyPose and GDR-Net do with their crops.

Pixel convention: OpenCV/BOP, pixel centres at integer coordinates. A crop is the affine map
``A`` of full-image pixels (u, v) to crop pixels: u' = s (u - x0), v' = s (v - y0), which
``cv2.warpAffine`` applies with the same convention; its camera is ``K_crop = A K`` (3 x 3).
Boxes are ``(x0, y0, x1, y1)`` [px] (``t6d.detection.Detection.box_xyxy``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.pose import Pose
from t6d.camera_transfer import transfer_pose


@dataclass(frozen=True)
class ZoomConfig:
    """``share``: the fraction of the crop's larger side the box's larger side spans (the object
    fills this much of the network's input); ``min_scale``: the fewest crop pixels per image pixel
    (0, the default: every box is fitted, the whole object in view; 1 kept large objects at the
    image's resolution and cut them at the crop's border, which left their depth unmeasurable);
    training jitter (uniform): the box centre moved by up to ``shift`` of its size, the share
    scaled by a factor in ``[1 - scale, 1 + scale]``."""

    share: float = 0.6
    min_scale: float = 0.0
    shift: float = 0.15
    scale: float = 0.25

    def __post_init__(self) -> None:
        if not 0 < self.share <= 1 or self.min_scale < 0 or not 0 <= self.shift < 1 or not 0 <= self.scale < 1:
            raise ValueError(f"invalid zoom setting {self}")


@dataclass(frozen=True)
class Crop:
    """A crop: ``A`` (2, 3) full-image pixels -> crop pixels, the crop's size (H, W) [px] and its
    virtual camera ``K`` (3, 3) [px]."""

    A: np.ndarray
    size: tuple[int, int]
    K: np.ndarray

    def image(self, rgb: np.ndarray) -> np.ndarray:
        """The crop of ``rgb`` (H0, W0, 3) uint8, resampled (area filter when shrinking, bilinear
        when enlarging; outside the image black)."""
        import cv2

        h, w = self.size
        shrink = self.A[0, 0] < 1.0
        return cv2.warpAffine(np.ascontiguousarray(rgb), self.A, (w, h),
                              flags=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0))

    def box(self, box_xyxy: np.ndarray) -> np.ndarray:
        """A full-image box (x0, y0, x1, y1) [px] in crop pixels."""
        b = np.asarray(box_xyxy, dtype=np.float64)
        s = self.A[0, 0]
        return np.array([s * b[0] + self.A[0, 2], s * b[1] + self.A[1, 2], s * b[2] + self.A[0, 2],
                         s * b[3] + self.A[1, 2]])


def crop_around(box_xyxy: np.ndarray, K: np.ndarray, size: tuple[int, int], config: ZoomConfig = ZoomConfig(),
                rng: np.random.Generator | None = None) -> Crop:
    """The crop of output ``size`` (H, W) [px] centred on ``box_xyxy`` (full-image pixels) whose
    larger side the box spans ``config.share`` of (jittered by ``rng`` when given: training),
    never zooming out below ``config.min_scale``; ``K`` (3, 3) the full image's intrinsics."""
    h, w = size
    x0, y0, x1, y1 = (float(v) for v in box_xyxy)
    bw, bh = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    share = config.share
    if rng is not None:
        cx += rng.uniform(-config.shift, config.shift) * bw
        cy += rng.uniform(-config.shift, config.shift) * bh
        share *= rng.uniform(1 - config.scale, 1 + config.scale)
    s = max(share * min(w / bw, h / bh), config.min_scale)  # crop pixels per image pixel
    # centre (cx, cy) -> the crop's centre ((w - 1) / 2, (h - 1) / 2), pixel centres at integers
    A = np.array([[s, 0.0, (w - 1) / 2 - s * cx], [0.0, s, (h - 1) / 2 - s * cy]])
    K_crop = np.vstack([A, [0.0, 0.0, 1.0]]) @ np.asarray(K, dtype=np.float64)
    return Crop(A, (int(h), int(w)), K_crop)


def network_target(T_cam_obj: Pose, K_image: np.ndarray, K_net: np.ndarray) -> Pose:
    """The pose a network that learned the camera ``K_net`` should answer for an object at
    ``T_cam_obj`` in an image of the camera ``K_image`` (a crop's virtual camera): the training
    target of a crop, the inverse of :func:`t6d.camera_transfer.transfer_pose` (which maps the
    answer back exactly)."""
    return transfer_pose(T_cam_obj, K_image, K_net)
