"""Estimators: the oracle returns the truth, the noisy oracle is seeded and has the asked-for
spread, every estimator accepts the ground-truth hand-off, and T6D-Direct returns Detections."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.pose import Pose
from t6d.detection import Detection
from t6d.estimators import (Estimator, NoisyOracleEstimator, OracleEstimator,
                            make_estimator)
from t6d.metrics import rotation_error_deg

RGB = np.zeros((48, 64, 3), np.uint8)
DEPTH = np.zeros((48, 64), np.float32)
K = np.array([[100.0, 0, 32], [0, 100.0, 24], [0, 0, 1]])


def _truth(n=3, seed=0):
    rng = np.random.default_rng(seed)
    return [Detection(i + 1, 1.0, Pose(Rotation.random(random_state=seed + i).as_matrix(),
                                       rng.uniform(-0.2, 0.2, 3) + [0, 0, 0.8])) for i in range(n)]


def test_oracle_returns_the_ground_truth_with_zero_error():
    gt = _truth()
    est = OracleEstimator()
    est.set_ground_truth(gt)
    out = est.estimate(RGB, DEPTH, K)
    assert [d.obj_id for d in out] == [d.obj_id for d in gt]
    for a, b in zip(out, gt):
        np.testing.assert_array_equal(a.R, b.R)
        np.testing.assert_array_equal(a.t, b.t)
        assert a.score == 1.0


def test_oracle_reads_a_ground_truth_callable():
    gt = _truth(2)
    out = OracleEstimator(ground_truth=lambda: gt).estimate(RGB, None, K)
    assert len(out) == 2


def test_oracle_without_ground_truth_raises_a_clear_error():
    with pytest.raises(RuntimeError, match="set_ground_truth"):
        OracleEstimator().estimate(RGB, DEPTH, K)


def test_empty_ground_truth_gives_no_detections():
    est = NoisyOracleEstimator(5.0, 5.0, seed=0)
    est.set_ground_truth([])
    assert est.estimate(RGB, DEPTH, K) == []


def test_noisy_oracle_is_reproducible_for_a_seed_and_reset_reseeds():
    gt = _truth()
    a, b = NoisyOracleEstimator(10.0, 5.0, seed=3), NoisyOracleEstimator(10.0, 5.0, seed=3)
    for e in (a, b):
        e.set_ground_truth(gt)
    ta = [d.t for d in a.estimate(RGB, DEPTH, K)]
    tb = [d.t for d in b.estimate(RGB, DEPTH, K)]
    np.testing.assert_array_equal(ta, tb)
    a.reset(3)
    np.testing.assert_array_equal([d.t for d in a.estimate(RGB, DEPTH, K)], ta)
    a.reset(4)
    assert not np.allclose([d.t for d in a.estimate(RGB, DEPTH, K)], ta)


def test_noisy_oracle_spread_matches_the_sigmas():
    gt = _truth(1)
    est = NoisyOracleEstimator(translation_sigma_mm=10.0, rotation_sigma_deg=4.0, seed=0)
    est.set_ground_truth(gt)
    dt, dr = [], []
    for _ in range(2000):
        (d,) = est.estimate(RGB, DEPTH, K)
        dt.append(d.t - gt[0].t)
        dr.append(rotation_error_deg(d.R, gt[0].R))
    dt = np.array(dt)
    np.testing.assert_allclose(dt.std(axis=0), 0.010, rtol=0.08)  # [m] per axis
    # |w| of a 3D Gaussian with per-axis sigma s has mean s * sqrt(8 / pi).
    np.testing.assert_allclose(np.mean(dr), 4.0 * np.sqrt(8 / np.pi), rtol=0.08)
    for d in est.estimate(RGB, DEPTH, K):
        np.testing.assert_allclose(d.R @ d.R.T, np.eye(3), atol=1e-9)


def test_zero_noise_is_the_oracle():
    gt = _truth()
    est = NoisyOracleEstimator(0.0, 0.0, seed=1)
    est.set_ground_truth(gt)
    for a, b in zip(est.estimate(RGB, DEPTH, K), gt):
        np.testing.assert_allclose(a.t, b.t)
        np.testing.assert_allclose(a.R, b.R, atol=1e-12)


def test_bad_inputs_and_names_raise_value_errors():
    est = OracleEstimator(ground_truth=lambda: [])
    with pytest.raises(ValueError, match="rgb"):
        est.estimate(np.zeros((4, 4)), None, K)
    with pytest.raises(ValueError, match="K must be"):
        est.estimate(RGB, None, np.eye(4))
    with pytest.raises(ValueError, match="sigmas"):
        NoisyOracleEstimator(-1.0, 0.0)
    with pytest.raises(ValueError, match="valid"):
        make_estimator("psychic")


def test_learned_estimators_ignore_ground_truth():
    """T6D-Direct (a tiny random network) gives the same detections before and after it is
    handed the truth, and none of them is a true pose: the truth reaches only the oracles."""
    import torch

    from t6d.models import build_model
    from tests.model_helpers import tiny_config

    assert not Estimator.uses_ground_truth and OracleEstimator.uses_ground_truth
    torch.manual_seed(0)
    est = make_estimator("t6d", model=build_model(tiny_config()).eval(), score_threshold=0.0, num_threads=1)
    assert not est.uses_ground_truth
    rgb = np.random.default_rng(1).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    before = est.estimate(rgb, DEPTH, K)
    truth = [Detection(d.obj_id, 1.0, Pose(Rotation.random(random_state=i).as_matrix(), [0.01 * i, 0.0, 0.7]))
             for i, d in enumerate(before)]
    est.set_ground_truth(truth)
    after = est.estimate(rgb, DEPTH, K)
    assert len(after) == len(before) > 0
    for a, b, gt in zip(after, before, truth):
        assert a.obj_id == b.obj_id and a.score == b.score
        np.testing.assert_array_equal(a.T_cam_obj.as_matrix(), b.T_cam_obj.as_matrix())
        assert not np.allclose(a.t, gt.t)


@pytest.mark.slow
def test_t6d_estimator_returns_detections_from_a_checkpoint(tmp_path):
    import torch

    from t6d.checkpoint import save_model
    from t6d.models import build_model
    from tests.model_helpers import tiny_config

    torch.manual_seed(0)
    path = save_model(build_model(tiny_config()).eval(), tmp_path / "tiny.safetensors")
    est = make_estimator("t6d", model=path, score_threshold=0.0, num_threads=1)
    rgb = np.random.default_rng(0).integers(0, 255, (96, 128, 3), dtype=np.uint8)
    dets = est.estimate(rgb, None, K)
    assert len(dets) == 6  # every query passes threshold 0
    assert all(isinstance(d, Detection) and d.R.shape == (3, 3) and d.t.shape == (3,) for d in dets)
    assert [d.score for d in dets] == sorted((d.score for d in dets), reverse=True)
