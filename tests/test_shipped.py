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
from t6d.evaluate import detection_score_threshold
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
    assert shipped_score_threshold() == card["score_threshold"] and "net of false ones" in card["score_threshold_rule"]


def test_the_score_threshold_keeps_the_most_right_detections_net_of_false_ones():
    T = Pose(np.eye(3), np.array([0.0, 0.0, 1.0]))
    # single-object images: right scores 0.90 .. 0.99, one false class at 0.30, a weaker duplicate
    single_gts = [GtPose(1, i, 5, T) for i in range(10)]
    single = [PoseEstimate(1, i, 5, 0.90 + i / 100, T) for i in range(10)]
    single += [PoseEstimate(1, 0, 6, 0.30, T), PoseEstimate(1, 3, 5, 0.001, T)]
    alone = detection_score_threshold([(single_gts, single)])
    # flat from 0.301 (above the false class) to 0.900 (the lowest right one): its middle
    assert alone.threshold == pytest.approx(0.6) and alone.kept == 10 and alone.instances == 10
    assert alone.false_kept == 0 and alone.false_total == 1
    # a clutter set in the same ids: right scores 0.05 .. 0.50 (10), false ones at 0.02 .. 0.20 (19);
    # image (1, 0) there holds class 7 only, so its class-5 detection is false although set one's
    # (1, 0) holds class 5
    clutter_gts = [GtPose(1, 0, 7, T)] + [GtPose(2, i, 5, T) for i in range(10)]
    clutter = [PoseEstimate(2, i, 5, 0.05 * (i + 1), T) for i in range(10)]
    clutter += [PoseEstimate(2, i % 10, 6, 0.02 + 0.01 * i, T) for i in range(18)] + [PoseEstimate(1, 0, 5, 0.2, T)]
    both = detection_score_threshold([(single_gts, single), (clutter_gts, clutter)])
    # net at t = right kept - false kept: (0.19, 0.20] 17 - 2 (the false 0.2 and 0.3), (0.20, 0.25] 16 - 1,
    # (0.25, 0.30] 15 - 1, above 0.30 at most 14, at 0.19 17 - 3: the run 0.191 .. 0.250 and its middle
    assert both.threshold == pytest.approx(0.22)
    assert (both.kept, both.false_kept, both.instances, both.false_total) == (16, 1, 21, 20)
    assert detection_score_threshold([(single_gts, single), (clutter_gts, clutter)]) == both  # deterministic
    with pytest.raises(ValueError, match="no held-out instance"):
        detection_score_threshold([([], single)])
