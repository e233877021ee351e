"""The T6D-Direct checkpoint shipped in the package: it loads, predicts, and is used by
``t6d bench --estimator t6d`` only for the objects it knows."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cli.main import main
from sim.pose import Pose
from t6d.checkpoint import load_model
from t6d.errors import CheckpointError
from t6d.evaluate import absent_class_score_ceiling, recall_score_threshold
from t6d.pose_table import GtPose, PoseEstimate
from t6d.shipped import shipped_card, shipped_checkpoint_for, shipped_paths, shipped_score_threshold


def test_the_shipped_checkpoint_loads_and_predicts():
    ckpt, card_path = shipped_paths()
    assert ckpt.is_file() and card_path.is_file(), "the package ships its checkpoint and model card"
    assert ckpt.stat().st_size <= 25 * 2**20
    card = shipped_card()
    model = load_model(ckpt).eval()
    assert sorted(model.config.obj_ids) == sorted(int(k) for k in card["objects"])
    rgb = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    with torch.inference_mode():
        (dets,) = model.predict(rgb, 0.0)
    assert len(dets) == model.config.num_queries
    for d in dets:
        assert d.obj_id in model.config.obj_ids and 0.0 <= d.score <= 1.0
        assert np.all(np.isfinite(d.T_cam_obj.t)) and np.allclose(d.T_cam_obj.R @ d.T_cam_obj.R.T, np.eye(3), atol=1e-5)


def test_the_shipped_checkpoint_is_refused_for_other_objects(standin_library):
    card = shipped_card()
    known = {int(k): v for k, v in card["objects"].items()}
    assert shipped_checkpoint_for(known) == shipped_paths()[0]
    with pytest.raises(CheckpointError, match="knows") as e:
        # the same BOP ids, but the stand-in primitives
        shipped_checkpoint_for({i: standin_library.by_id(i).name for i in known if i in standin_library})
    assert "\n" not in str(e.value)


def test_bench_t6d_without_checkpoint_on_standins_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("T6D_MODELS_DIR", raising=False)
    assert main(["bench", "--estimator", "t6d", "--objects", "4", "--seeds", "1", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("t6d bench:") and "shipped" in err and len(err.splitlines()) == 1


def test_the_card_carries_the_benchmark_score_threshold_and_the_rule_that_made_it():
    assert 0.0 < shipped_score_threshold() < 1.0
    card = shipped_card()
    assert shipped_score_threshold() == card["score_threshold"] and "99 %" in card["score_threshold_rule"]
    # 20 instances whose best right-class score is 0.01 .. 0.20; a wrong class scores 0.9
    T = Pose(np.eye(3), np.array([0.0, 0.0, 1.0]))
    gts = [GtPose(1, i, 5, T) for i in range(20)]
    ests = [PoseEstimate(1, i, 5, (i + 1) / 100, T) for i in range(20)] + [PoseEstimate(1, 0, 6, 0.9, T)]
    ests += [PoseEstimate(1, 3, 5, 0.001, T)]  # a weaker duplicate does not lower its instance's best
    assert recall_score_threshold(gts, ests, 0.95) == 0.02  # 19 of 20 keep >= 0.02
    assert recall_score_threshold(gts, ests, 1.0) == 0.01
    assert recall_score_threshold(gts, ests[:10], 0.95) == 0.0  # half the instances have no detection
    with pytest.raises(ValueError):
        recall_score_threshold(gts, ests, 0.0)
    # the wrong class 6 (not in image 0) scored 0.9: the ceiling is just above it, the right class
    # 5's detections do not count however low
    assert absent_class_score_ceiling(gts, ests) == pytest.approx(0.901)
    assert absent_class_score_ceiling(gts, ests[:20]) == 0.0
    assert absent_class_score_ceiling(gts, ests[:20] + [PoseEstimate(1, 30, 5, 0.5, T)]) == pytest.approx(0.501)  # no gt there
