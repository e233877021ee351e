"""Checks that an image is a camera's picture of a scene, not a blank buffer: what the tests of
every path that hands images to an estimator assert (the benchmark's env renders none for the oracles)."""

import numpy as np


def assert_real_rgb(rgb) -> None:
    """(H, W, 3) uint8 with content: bright pixels, spread, and many distinct colours."""
    rgb = np.asarray(rgb)
    assert rgb.dtype == np.uint8 and rgb.ndim == 3 and rgb.shape[2] == 3, (rgb.dtype, rgb.shape)
    assert rgb.max() > 60 and rgb.std() > 8, f"blank rgb: max {rgb.max()}, std {rgb.std():.1f}"
    assert len(np.unique(rgb.reshape(-1, 3)[::7], axis=0)) > 100, "rgb of a few flat colours"


def assert_real_depth(depth) -> None:
    """(H, W) depth [m]: mostly valid (> 0), at table distances (0.3-5 m), not one value."""
    depth = np.asarray(depth, dtype=np.float64)
    assert depth.ndim == 2 and np.isfinite(depth).all()
    valid = depth[depth > 0]
    assert valid.size > 0.5 * depth.size, f"depth {100 * valid.size / depth.size:.0f} % valid"
    assert 0.3 < np.median(valid) < 5.0 and valid.std() > 1e-3, (np.median(valid), valid.std())
