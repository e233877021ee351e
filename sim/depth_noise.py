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
    min_depth: nearer surfaces read 0 (a stereo camera's minimum range) [m]; 0 = none.
    name: the label of a named sensor (``kinect``, ``d405``); "" = spelled out by its values.
    """

    axial_a: float = KINECT_AXIAL_A
    axial_b: float = KINECT_AXIAL_B
    axial_z0: float = KINECT_AXIAL_Z0
    edge_jump: float = 0.02
    edge_dropout: float = 0.5
    edge_width: int = 1
    min_depth: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        if min(self.axial_a, self.axial_b, self.edge_jump, self.min_depth) < 0 or not 0 <= self.edge_dropout <= 1 \
                or self.edge_width < 0:
            raise ValueError(f"invalid depth noise setting {self}")

    @property
    def label(self) -> str:
        """Short text for records and episode keys (``kinect`` for the default setting, a named
        sensor's name)."""
        if self == DepthNoiseConfig():
            return "kinect"
        if self.name:
            return self.name
        return (f"a{self.axial_a:g}b{self.axial_b:g}z{self.axial_z0:g}"
                f"e{self.edge_jump:g}p{self.edge_dropout:g}w{self.edge_width}"
                + (f"m{self.min_depth:g}" if self.min_depth else ""))


KINECT = DepthNoiseConfig()

# Intel RealSense D405, the short-range stereo camera made for wrists (datasheet 337029, rev. 017:
# baseline 18 mm, ideal range 7-50 cm, depth FOV 87 x 58 deg). Its RMS depth error follows Intel's
# stereo formula (white paper "Tuning depth cameras for best performance"):
# RMS(z) = z^2 * subpixel / (f * baseline), subpixel 0.08 px, f = 390 px at the 640 x 480 stream
# (envs.robots.wrist_camera) -> sigma_z = 0.0114 z^2 [m] (1.0 mm at 0.3 m, 2.8 mm at 0.5 m). Nearer
# than 7 cm it measures nothing. Edges drop out as a stereo matcher's do (the Kinect's setting).
D405_BASELINE = 0.018  # [m]
D405_SUBPIXEL = 0.08  # [px]
D405_FOCAL_PX = 390.0  # [px] at 640 x 480
D405 = DepthNoiseConfig(axial_a=0.0, axial_b=D405_SUBPIXEL / (D405_FOCAL_PX * D405_BASELINE), axial_z0=0.0,
                        min_depth=0.07, name="d405")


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
    if config.min_depth > 0:
        drop |= clean < config.min_depth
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


__all__ = ["DepthNoiseConfig", "KINECT", "D405", "add_depth_noise", "axial_sigma", "depth_edges", "frame_with_depth", "parse_depth_noise"]
