"""Depth-sensor noise for rendered depth images: axial noise growing with distance squared and
dropout at depth edges, as a structured-light RGB-D camera shows them.

The model follows the figures measured for the Kinect (v1) by Nguyen, Izadi and Lovell,
"Modeling Kinect Sensor Noise for Improved 3D Reconstruction and Tracking" (3DIMPVT 2012):
axial standard deviation ``sigma_z(z) = 0.0012 + 0.0019 (z - 0.4)^2`` [m] for surfaces seen at
up to ~60 deg (1.5 mm at 0.8 m, 2.2 mm at 1.1 m), and missing depth where the surface
changes depth abruptly (object silhouettes against the table), where the projector's pattern
cannot be matched. The Intel RealSense D435 has the same quadratic growth (its datasheet's RMS
error is 2 % of depth at 2 m, i.e. ~1 mm at 0.7 m). Lateral noise (sub-pixel) is left out.

Depth arrays are (H, W) float32 metres along the optical axis, 0 = no measurement (the
renderer's and BOP's convention); noise never turns a missing pixel into a measured one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Nguyen et al. 2012, Kinect v1 axial noise: sigma_z(z) = A + B (z - Z0)^2 [m].
KINECT_AXIAL_A = 0.0012  # [m]
KINECT_AXIAL_B = 0.0019  # [1/m]
KINECT_AXIAL_Z0 = 0.4  # [m]


@dataclass(frozen=True)
class DepthNoiseConfig:
    """A depth-noise setting (lengths [m]).

    axial_a, axial_b, axial_z0: ``sigma_z(z) = axial_a + axial_b (z - axial_z0)^2``.
    edge_jump: a pixel is on a depth edge when a 4-neighbour's depth differs by more than this.
    edge_dropout: probability that an edge pixel (or its neighbour within ``edge_width`` px)
        reads 0 (no measurement).
    edge_width: dilation of the edge band [px].
    """

    axial_a: float = KINECT_AXIAL_A
    axial_b: float = KINECT_AXIAL_B
    axial_z0: float = KINECT_AXIAL_Z0
    edge_jump: float = 0.02
    edge_dropout: float = 0.5
    edge_width: int = 1

    def __post_init__(self) -> None:
        if min(self.axial_a, self.axial_b, self.edge_jump) < 0 or not 0 <= self.edge_dropout <= 1 \
                or self.edge_width < 0:
            raise ValueError(f"invalid depth noise setting {self}")

    @property
    def label(self) -> str:
        """Short text for records and episode keys (``kinect`` for the default setting)."""
        if self == DepthNoiseConfig():
            return "kinect"
        return (f"a{self.axial_a:g}b{self.axial_b:g}z{self.axial_z0:g}"
                f"e{self.edge_jump:g}p{self.edge_dropout:g}w{self.edge_width}")


KINECT = DepthNoiseConfig()


def axial_sigma(depth: np.ndarray, config: DepthNoiseConfig = KINECT) -> np.ndarray:
    """Axial noise standard deviation [m] at each depth [m]."""
    return config.axial_a + config.axial_b * (np.asarray(depth, dtype=np.float64) - config.axial_z0) ** 2


def depth_edges(depth: np.ndarray, jump: float) -> np.ndarray:
    """(H, W) bool: pixels whose depth differs from a 4-neighbour's by more than ``jump`` [m],
    or that border a missing pixel (both sides of the discontinuity)."""
    d = np.asarray(depth, dtype=np.float64)
    edge = np.zeros(d.shape, dtype=bool)
    valid = d > 0
    for axis in (0, 1):
        a = np.take(d, range(d.shape[axis] - 1), axis=axis)
        b = np.take(d, range(1, d.shape[axis]), axis=axis)
        va = np.take(valid, range(d.shape[axis] - 1), axis=axis)
        vb = np.take(valid, range(1, d.shape[axis]), axis=axis)
        step = (np.abs(a - b) > jump) | (va != vb)
        if axis == 0:
            edge[:-1] |= step
            edge[1:] |= step
        else:
            edge[:, :-1] |= step
            edge[:, 1:] |= step
    return edge & valid


def add_depth_noise(depth: np.ndarray, rng: np.random.Generator,
                    config: DepthNoiseConfig = KINECT) -> np.ndarray:
    """A noisy copy of ``depth`` ((H, W) float32 [m], 0 = missing), drawn from ``rng``.

    Edges are found on the clean depth; dropped pixels read 0; noisy depths stay > 0.
    """
    import cv2

    clean = np.asarray(depth, dtype=np.float32)
    valid = clean > 0
    noisy = clean.astype(np.float64) + rng.standard_normal(clean.shape) * axial_sigma(clean, config)
    edge = depth_edges(clean, config.edge_jump)
    if config.edge_width > 0 and edge.any():
        k = 2 * config.edge_width + 1
        edge = cv2.dilate(edge.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool) & valid
    drop = edge & (rng.random(clean.shape) < config.edge_dropout)
    out = np.where(valid & ~drop, np.maximum(noisy, 1e-4), 0.0)
    return out.astype(np.float32)


def frame_with_depth(frame, depth: np.ndarray):
    """A :class:`sim.render.Frame` with another depth image [m] (a noisy one), each object's
    ``px_count_valid`` (BOP: mask pixels with depth > 0) recounted on it."""
    import dataclasses

    objects = tuple(dataclasses.replace(o, px_count_valid=int((o.mask & (depth > 0)).sum())) for o in frame.objects)
    return dataclasses.replace(frame, depth=depth, objects=objects)


def parse_depth_noise(text: str) -> DepthNoiseConfig | None:
    """``"off"`` / ``"none"`` -> None; ``"kinect"`` / ``"on"`` -> the default setting."""
    t = text.strip().lower()
    if t in ("off", "none", "0", "false"):
        return None
    if t in ("kinect", "on", "1", "true"):
        return KINECT
    raise ValueError(f"depth noise must be 'kinect' (on) or 'off', found {text!r}")


__all__ = ["DepthNoiseConfig", "KINECT", "add_depth_noise", "axial_sigma", "depth_edges", "frame_with_depth", "parse_depth_noise"]
