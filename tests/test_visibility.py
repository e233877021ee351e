"""Detection recall and pose error against the visible fraction (t6d.visibility), on hand-made
instances whose answers are known."""

import math

import numpy as np
import pytest

from sim.pose import Pose
from t6d.pose_table import GtPose, PoseEstimate, PoseRecord
from t6d.visibility import (false_positives, recall_at_visibility, visibility_summary, visibility_table,
                            visibility_to_markdown)

I = Pose(np.eye(3), np.array([0.0, 0.0, 1.0]))


def gt(im_id, obj_id, visib):
    return GtPose(0, im_id, obj_id, I, visib)


def hit(g, score, ray_m=0.01, rot=5.0):
    return PoseRecord(g.scene_id, g.im_id, g.obj_id, score, 0.01, 0.01, rot, abs(ray_m), ray_m, 0.002)


def test_recall_counts_only_picks_at_the_threshold_among_instances_visible_enough():
    gts = [gt(0, 1, 0.95), gt(0, 2, 0.4), gt(1, 1, 0.2), gt(1, 3, 1.0), gt(2, 4, math.nan)]
    records = [hit(gts[0], 0.9), hit(gts[1], 0.2), hit(gts[2], 0.9), PoseRecord.miss(gts[3]), hit(gts[4], 0.9)]
    assert recall_at_visibility(gts, records, 0.36) == (1, 3)  # 0.4-visible scored 0.2; the miss; NaN left out
    assert recall_at_visibility(gts, records, 0.1) == (2, 3)
    rows = visibility_table(gts, records, 0.36)
    by_bin = {(r.lo, r.hi): r for r in rows}
    assert by_bin[(0.1, 0.3)].instances == 1 and by_bin[(0.1, 0.3)].detected == 1
    assert by_bin[(0.9, 1.0)].instances == 2 and by_bin[(0.9, 1.0)].recall == 0.5  # 1.0 falls in the last bin
    assert by_bin[(0.9, 1.0)].median_ray_mm == pytest.approx(10.0) and math.isnan(by_bin[(0.7, 0.9)].median_rot_deg)
    assert sum(r.instances for r in rows) == 4


def test_false_positives_are_detections_of_a_class_absent_from_their_image():
    gts = [gt(0, 1, 1.0), gt(1, 2, 1.0)]
    estimates = [PoseEstimate(0, 0, 1, 0.9, I), PoseEstimate(0, 0, 2, 0.5, I), PoseEstimate(0, 1, 1, 0.3, I),
                 PoseEstimate(0, 1, 2, 0.99, I)]
    assert false_positives(gts, estimates, 0.36) == (1, 2)  # (0, 2) at 0.5; (1, 1) at 0.3 is below
    assert false_positives(gts, estimates, 0.0) == (2, 2)


def test_the_summary_is_json_ready_and_renders():
    gts = [gt(0, 1, 0.8), gt(0, 2, 0.5)]
    records = [hit(gts[0], 0.9), PoseRecord.miss(gts[1])]
    summary = visibility_summary(gts, records, [PoseEstimate(0, 0, 1, 0.9, I)], 0.36)
    assert summary["recall"] == 0.5 and summary["false_positives_per_frame"] == 0.0
    assert all(b["median_ray_mm"] is None for b in summary["bins"] if not b["detected"])
    text = visibility_to_markdown(summary)
    assert "recall 50.0 %" in text and "| 70-90 % | 1 | 1 | 100.0 |" in text
    with pytest.raises(ValueError):
        visibility_table(gts, records[:1], 0.1)
