"""Tests of t6d.metrics and t6d.pose_table on hand-made inputs whose answers are known."""

from __future__ import annotations

import csv
import io
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.transform import Rotation

from sim.pose import Pose
from t6d import metrics
from t6d.pose_table import (
    GtPose,
    PoseEstimate,
    PoseRecord,
    evaluate_poses,
    load_bop_results,
    per_object_table,
    save_bop_results,
    select_posecnn,
    table_to_csv,
    table_to_markdown,
)

I3, Z3 = np.eye(3), np.zeros(3)


def rot(axis, angle_deg) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    return Rotation.from_rotvec(np.radians(angle_deg) * axis / np.linalg.norm(axis)).as_matrix()


def cloud(n=200, seed=0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-0.05, 0.05, size=(n, 3))  # [m]


def ring(k=12, radius=0.04, heights=(-0.02, 0.0, 0.03)) -> np.ndarray:
    """k points equally spaced on circles about z: symmetric under rotations by 360/k deg."""
    a = 2 * np.pi * np.arange(k) / k
    return np.concatenate(
        [np.stack([radius * np.cos(a), radius * np.sin(a), np.full(k, h)], 1) for h in heights]
    )


def vocap_matlab_loop(errors, max_distance=0.1) -> float:
    """Line-by-line transcription of the YCB-Video toolbox (plot_accuracy_keyframe.m), kept
    independent of the vectorised port: D(D > max_distance) = inf; d = sort(D); accuracy =
    cumsum(ones(1, n)) / n; then VOCap(d, accuracy) with its explicit loops."""
    D = [math.inf if (math.isnan(e) or e > max_distance) else float(e) for e in errors]
    d = sorted(D)
    n = len(d)
    accuracy = [(k + 1) / n for k in range(n)]
    rec = [x for x in d if math.isfinite(x)]
    prec = [a for x, a in zip(d, accuracy) if math.isfinite(x)]
    if not rec:
        return 0.0
    mrec = [0.0, *rec, 0.1]
    mpre = [0.0, *prec, prec[-1]]
    for i in range(1, len(mpre)):
        mpre[i] = max(mpre[i], mpre[i - 1])
    idx = [i for i in range(1, len(mrec)) if mrec[i] != mrec[i - 1]]
    return sum((mrec[i] - mrec[i - 1]) * mpre[i] for i in idx) * 10


rotations = st.builds(
    lambda q: Rotation.from_quat(q).as_matrix(),
    hnp.arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1),
)
translations = hnp.arrays(np.float64, 3, elements=st.floats(-0.5, 0.5))
point_sets = hnp.arrays(
    np.float64, st.tuples(st.integers(1, 60), st.just(3)), elements=st.floats(-0.1, 0.1)
)


# ---- ADD / ADD-S / ADD(-S) ------------------------------------------------------------------


def test_add_and_adds_are_zero_at_ground_truth():
    R, t, pts = rot([1, 2, 3], 40), np.array([0.1, -0.2, 0.8]), cloud()
    assert metrics.add(R, t, R, t, pts) == pytest.approx(0.0, abs=1e-12)
    assert metrics.adds(R, t, R, t, pts) == pytest.approx(0.0, abs=1e-12)


def test_add_of_a_pure_translation_is_the_length_of_the_offset():
    R, pts, dt = rot([0, 1, 1], 25), cloud(), np.array([0.003, -0.004, 0.012])
    assert metrics.add(R, dt, R, Z3, pts) == pytest.approx(0.013, rel=1e-12)


def test_add_of_a_rotation_about_the_origin_is_known_for_points_on_a_circle():
    # Every point at radius r moves a chord 2 r sin(theta / 2).
    pts = ring(k=8, radius=0.05, heights=(0.0,))
    assert metrics.add(rot([0, 0, 1], 60), Z3, I3, Z3, pts) == pytest.approx(0.05)


@settings(max_examples=60, deadline=None)
@given(rotations, translations, rotations, translations, point_sets)
def test_adds_never_exceeds_add(R_est, t_est, R_gt, t_gt, pts):
    assert metrics.adds(R_est, t_est, R_gt, t_gt, pts) <= (
        metrics.add(R_est, t_est, R_gt, t_gt, pts) + 1e-12
    )


@settings(max_examples=40, deadline=None)
@given(rotations, translations, rotations, translations, point_sets)
def test_adds_with_a_kd_tree_equals_the_brute_force_all_pairs_value(R_est, t_est, R_gt, t_gt, pts):
    fast = metrics.adds(R_est, t_est, R_gt, t_gt, pts)
    slow = metrics.adds_bruteforce(R_est, t_est, R_gt, t_gt, pts, chunk=7)
    assert fast == pytest.approx(slow, rel=1e-9, abs=1e-12)


def test_adds_is_zero_for_a_symmetric_model_rotated_about_its_axis_while_add_is_not():
    pts, t = ring(k=12), np.array([0.0, 0.1, 0.7])
    R_gt = rot([1, 0, 0], 20)
    R_est = R_gt @ rot([0, 0, 1], 90)  # 3 steps of 30 deg about the model's own z axis
    assert metrics.adds(R_est, t, R_gt, t, pts) == pytest.approx(0.0, abs=1e-12)
    assert metrics.add(R_est, t, R_gt, t, pts) > 0.05


def test_add_or_adds_uses_adds_only_for_symmetric_objects():
    pts, R_est = ring(k=12), rot([0, 0, 1], 30)
    assert metrics.add_or_adds(R_est, Z3, I3, Z3, pts, symmetric=True) == pytest.approx(
        metrics.adds(R_est, Z3, I3, Z3, pts)
    )
    assert metrics.add_or_adds(R_est, Z3, I3, Z3, pts, symmetric=False) == pytest.approx(
        metrics.add(R_est, Z3, I3, Z3, pts)
    )


def test_metrics_accept_column_translations_and_reject_bad_shapes():
    pts = cloud()
    assert metrics.add(I3, np.ones((3, 1)), I3, np.ones(3), pts) == pytest.approx(0.0)
    with pytest.raises(ValueError, match="shape"):
        metrics.add(np.eye(4), Z3, I3, Z3, pts)
    with pytest.raises(ValueError, match="N, 3"):
        metrics.adds(I3, Z3, I3, Z3, np.zeros((0, 3)))


# ---- rotation and translation error ---------------------------------------------------------


@pytest.mark.parametrize("angle", [0.0, 1e-4, 12.5, 90.0, 179.0, 180.0])
def test_rotation_error_of_a_known_rotation_is_its_angle_in_degrees(angle):
    R_gt = rot([0.3, -1, 2], 70)
    R_est = rot([1, 1, 0], angle) @ R_gt
    assert metrics.rotation_error_deg(R_est, R_gt) == pytest.approx(angle, abs=1e-5)


def test_rotation_error_is_finite_when_round_off_pushes_the_cosine_past_one():
    assert metrics.rotation_error_deg(I3 * (1 + 1e-12), I3) == 0.0
    flip = np.diag([-1.0, -1.0, 1.0]) * (1 + 1e-12)
    assert metrics.rotation_error_deg(flip, I3) == pytest.approx(180.0)


def test_translation_error_is_the_euclidean_distance_in_metres():
    assert metrics.translation_error([0.1, 0.2, 0.3], [0.1, 0.23, 0.34]) == pytest.approx(0.05)


# ---- symmetric sets -------------------------------------------------------------------------


def test_posecnn_symmetric_set_is_bowl_wood_block_both_clamps_and_foam_brick():
    assert metrics.symmetric_obj_ids() == {13, 16, 19, 20, 21}
    assert metrics.symmetric_obj_ids("bop") == {1, 13, 14, 16, 18, 19, 20, 21}
    assert metrics.symmetric_obj_ids("posecnn") < metrics.symmetric_obj_ids("bop")
    with pytest.raises(ValueError, match="valid"):
        metrics.symmetric_obj_ids("tless")


# ---- VOCap AUC ------------------------------------------------------------------------------


def test_the_vocap_curve_is_the_step_the_auc_sums():
    mrec, mpre = metrics.vocap_curve([0.06, 0.02, np.inf, 0.2])
    np.testing.assert_allclose(mrec, [0.0, 0.02, 0.06, 0.1])
    np.testing.assert_allclose(mpre, [0.0, 0.25, 0.5, 0.5])
    area = np.sum(np.diff(mrec) * mpre[1:]) / 0.1
    assert metrics.vocap_auc([0.06, 0.02, np.inf, 0.2]) == pytest.approx(area)
    mrec, mpre = metrics.vocap_curve([np.inf])
    assert mrec.tolist() == [0.0, 0.1] and mpre.tolist() == [0.0, 0.0]


def test_auc_of_all_zero_errors_is_one():
    assert metrics.vocap_auc(np.zeros(7)) == pytest.approx(1.0)


@pytest.mark.parametrize("n", [1, 4, 10])
def test_auc_of_errors_spread_uniformly_up_to_the_threshold_is_n_plus_one_over_two_n(n):
    # errors 0.1 k / n, k = 1..n: interval k has width 0.1 / n and height k / n (right end).
    errors = 0.1 * np.arange(1, n + 1) / n
    assert metrics.vocap_auc(errors) == pytest.approx((n + 1) / (2 * n))


def test_auc_counts_misses_as_failures_whether_inf_or_nan():
    # [0.05, miss]: heights 0.5 on [0, 0.05] (right end) and 0.5 on [0.05, 0.1] -> 0.5.
    assert metrics.vocap_auc([0.05, np.inf]) == pytest.approx(0.5)
    assert metrics.vocap_auc([0.05, np.nan]) == pytest.approx(0.5)
    assert metrics.vocap_auc([0.0, 0.0, np.inf, np.nan]) == pytest.approx(0.5)


def test_auc_with_ties_takes_the_accuracy_of_the_first_of_each_tie():
    # mrec = [0, .02, .02, .06, .06, .1], mpre = [0, .25, .5, .75, 1, 1]:
    # 0.02 * 0.25 + 0.04 * 0.75 + 0.04 * 1 = 0.075 -> 0.75.
    assert metrics.vocap_auc([0.06, 0.02, 0.06, 0.02]) == pytest.approx(0.75)


def test_auc_of_errors_all_above_the_threshold_is_zero():
    assert metrics.vocap_auc([0.1000001, 0.5, np.inf]) == 0.0


def test_auc_keeps_an_error_equal_to_the_threshold_and_drops_one_just_above():
    assert metrics.vocap_auc([0.1]) == pytest.approx(1.0)
    assert metrics.vocap_auc([0.1 + 1e-9]) == 0.0


def test_auc_rejects_empty_and_negative_errors():
    with pytest.raises(ValueError, match="at least one"):
        metrics.vocap_auc([])
    with pytest.raises(ValueError, match=">= 0"):
        metrics.vocap_auc([0.01, -0.001])


@settings(max_examples=150, deadline=None)
@given(
    st.lists(
        st.one_of(
            st.sampled_from([0.0, 0.01, 0.02, 0.05, 0.1, 0.11, math.inf, math.nan]),
            st.floats(0.0, 0.15),
        ),
        min_size=1,
        max_size=40,
    )
)
def test_auc_equals_a_loop_transcription_of_the_ycb_video_toolbox(errors):
    assert metrics.vocap_auc(errors) == pytest.approx(vocap_matlab_loop(errors), abs=1e-12)


def test_accuracy_below_a_threshold_is_strict_and_fails_misses():
    errors = [0.005, 0.01, 0.02, np.inf, np.nan]
    assert metrics.accuracy_below(errors, 0.01) == pytest.approx(1 / 5)
    assert metrics.accuracy_below(errors, [0.01, 0.02, 0.03, 1.0, 1.0]) == pytest.approx(3 / 5)


# ---- PoseCNN protocol and records -----------------------------------------------------------


def est(im_id, obj_id, score, t=(0.0, 0.0, 0.5), scene_id=1, time=-1.0):
    return PoseEstimate(scene_id, im_id, obj_id, score, Pose(I3, np.array(t)), time)


def gt(im_id, obj_id, t=(0.0, 0.0, 0.5), scene_id=1):
    return GtPose(scene_id, im_id, obj_id, Pose(I3, np.array(t)))


def test_posecnn_protocol_picks_the_highest_scoring_estimate_of_the_class_in_the_image():
    gts = [gt(1, 2), gt(1, 5), gt(2, 2)]
    ests = [
        est(1, 2, 0.4), est(1, 2, 0.9), est(1, 2, 0.7),  # image 1: three of class 2
        est(1, 3, 0.99),  # a class with no ground truth in the image
        est(3, 5, 0.8),  # class 5, but in another image
        est(2, 2, 0.1, scene_id=7),  # image 2 of another scene
    ]
    pairs = select_posecnn(gts, ests)
    assert [g for g, _ in pairs] == gts
    assert pairs[0][1].score == 0.9
    assert pairs[1][1] is None  # no class-5 estimate in image 1 -> miss
    assert pairs[2][1] is None


def test_a_ground_truth_object_without_detection_is_a_miss_with_infinite_errors():
    pts = {2: cloud()}
    records = evaluate_poses([gt(1, 2), gt(2, 2)], [est(1, 2, 0.8, t=(0.0, 0.01, 0.5))], pts)
    hit, miss = records
    assert hit.detected and hit.score == 0.8
    assert hit.add == pytest.approx(0.01) and hit.trans_err == pytest.approx(0.01)
    assert hit.trans_err_mm == pytest.approx(10.0) and hit.rot_err_deg == pytest.approx(0.0)
    assert not miss.detected and math.isnan(miss.score)
    assert miss.add == miss.adds == miss.trans_err == miss.rot_err_deg == math.inf


def test_records_split_the_translation_error_along_the_ray_and_the_medians_leave_misses_out():
    from t6d.pose_table import median_errors, median_errors_to_markdown

    pts = {2: cloud(), 5: cloud()}
    gts = [gt(1, 2), gt(2, 2), gt(3, 2), gt(1, 5)]  # every object on the optical axis at 0.5 m
    ests = [est(1, 2, 0.8, t=(0.0, 0.003, 0.52)),  # 20 mm too far, 3 mm across
            est(2, 2, 0.8, t=(0.004, 0.0, 0.46)),  # 40 mm too near, 4 mm across
            est(1, 5, 0.8, t=(0.0, 0.0, 0.5))]  # exact; image 3's class-2 object is missed
    records = evaluate_poses(gts, ests, pts)
    assert records[0].trans_ray == pytest.approx(0.02) and records[0].trans_lateral == pytest.approx(0.003)
    assert records[1].trans_ray == pytest.approx(-0.04) and records[1].trans_lateral == pytest.approx(0.004)
    assert records[2].trans_ray == records[2].trans_lateral == math.inf  # the miss
    table = median_errors(records)
    assert table[2]["instances"] == 3 and table[2]["with_pose"] == 2
    assert table[2]["median_ray_mm"] == pytest.approx(30.0) and table[2]["median_lateral_mm"] == pytest.approx(3.5)
    assert table[2]["median_rot_err_deg"] == pytest.approx(0.0)
    assert table["all"]["with_pose"] == 3 and table["all"]["median_ray_mm"] == pytest.approx(20.0)
    nothing = median_errors([PoseRecord.miss(gt(1, 2))])[2]
    assert nothing["with_pose"] == 0 and nothing["median_ray_mm"] is None
    markdown = median_errors_to_markdown(table, names={2: "002_master_chef_can", 5: "005_tomato_soup_can"})
    assert "| master_chef_can | 30.0 | 3.5 | 0.0 | 2 / 3 |" in markdown and "| ALL | 20.0 |" in markdown


def test_an_estimate_is_made_from_any_detection_with_obj_id_score_and_pose():
    class Det:  # the shape of an estimator's Detection
        obj_id, score, T_cam_obj = 5, 0.6, Pose(I3, np.array([0.0, 0.0, 0.4]))

    e = PoseEstimate.from_detection(Det(), scene_id=48, im_id=7, time=0.02)
    assert (e.scene_id, e.im_id, e.obj_id, e.score, e.time) == (48, 7, 5, 0.6, 0.02)
    assert e.T_cam_obj is Det.T_cam_obj


def test_evaluate_poses_with_no_estimates_at_all_gives_only_misses():
    records = evaluate_poses([gt(1, 2)], [], {2: cloud()})
    assert [r.detected for r in records] == [False]


@pytest.mark.parametrize("bad", ["nan_t", "inf_t", "nan_R"])
def test_a_non_finite_estimate_is_a_miss_with_one_warning_naming_image_and_object(bad, caplog):
    R, t = I3.copy(), np.array([0.0, 0.0, 0.5])
    if bad == "nan_t":
        t[1] = np.nan
    elif bad == "inf_t":
        t[2] = np.inf
    else:
        R[0, 0] = np.nan
    broken = PoseEstimate(3, 7, 2, 0.9, Pose(R, t))
    fine = est(8, 2, 0.9, t=(0.0, 0.01, 0.5), scene_id=3)
    with caplog.at_level("WARNING", logger="t6d.pose_table"):
        records = evaluate_poses([gt(7, 2, scene_id=3), gt(8, 2, scene_id=3)], [broken, fine], {2: cloud()})
    miss, hit = records
    assert not miss.detected and math.isnan(miss.score) and miss.add == miss.adds == math.inf
    assert hit.detected and hit.add == pytest.approx(0.01)
    warnings = [r for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1
    assert "scene 3 image 7 obj_id 2" in warnings[0].getMessage()


def test_evaluate_poses_names_the_object_that_has_no_model_points():
    with pytest.raises(ValueError, match="obj_id 9"):
        evaluate_poses([gt(1, 9)], [], {2: cloud()})


# ---- per-object table -----------------------------------------------------------------------


def rec(obj_id, add, adds):
    return PoseRecord(1, 0, obj_id, 1.0, add, adds, 0.0, 0.0)


def crafted_records():
    return [
        rec(2, 0.02, 0.0), rec(2, 0.06, 0.0),  # cracker_box: ADD-S AUC 1.0, ADD AUC 0.9
        rec(13, 0.08, 0.01), PoseRecord.miss(gt(0, 13)),  # bowl*: ADD(-S) = ADD-S, AUC 0.5
    ]


def test_per_object_table_has_table_1_values_and_a_mean_over_objects():
    rows = per_object_table(crafted_records(), diameters={2: 0.3, 13: 0.2})
    assert [r.name for r in rows] == ["cracker_box", "bowl*", "MEAN"]
    cracker, bowl, mean = rows
    assert (cracker.auc_adds, cracker.auc_add_s, cracker.acc_add_s_01d) == pytest.approx(
        (1.0, 0.9, 0.5)
    )
    assert (bowl.auc_adds, bowl.auc_add_s, bowl.acc_add_s_01d) == pytest.approx((0.5, 0.5, 0.5))
    assert (mean.auc_adds, mean.auc_add_s, mean.acc_add_s_01d) == pytest.approx((0.75, 0.7, 0.5))
    assert (mean.obj_id, mean.n_instances) == (None, 4)


def test_the_all_row_pools_every_instance_instead_of_averaging_objects():
    rows = per_object_table(crafted_records(), diameters={2: 0.3, 13: 0.2}, include_all=True)
    assert [r.name for r in rows] == ["cracker_box", "bowl*", "MEAN", "ALL"]
    pooled = rows[-1]
    # ADD(-S) pooled: [0.02, 0.06, 0.01 (bowl uses ADD-S), miss]; 0.1d: 0.02 < 0.03, 0.01 < 0.02.
    assert pooled.auc_add_s == pytest.approx(vocap_matlab_loop([0.02, 0.06, 0.01, math.inf]))
    assert pooled.auc_adds == pytest.approx(metrics.vocap_auc([0.0, 0.0, 0.01, math.inf]))
    assert (pooled.acc_add_s_01d, pooled.n_instances) == (pytest.approx(0.5), 4)


def test_bop_symmetric_set_scores_the_master_chef_can_with_adds():
    records = [rec(1, 0.02, 0.0), rec(1, 0.06, 0.0)]
    (posecnn, _) = per_object_table(records)
    (bop, _) = per_object_table(records, symmetric_ids=metrics.BOP_YCBV_SYMMETRIC_OBJ_IDS)
    assert (posecnn.name, posecnn.auc_add_s) == ("master_chef_can", pytest.approx(0.9))
    assert (bop.name, bop.auc_add_s) == ("master_chef_can*", pytest.approx(1.0))


def test_per_object_table_as_markdown_in_percent_with_one_decimal():
    md = table_to_markdown(per_object_table(crafted_records(), diameters={2: 0.3, 13: 0.2}))
    assert md.splitlines() == [
        "| Object | AUC of ADD-S | AUC of ADD(-S) | ADD(-S) 0.1d | N |",
        "|---|---:|---:|---:|---:|",
        "| cracker_box | 100.0 | 90.0 | 50.0 | 2 |",
        "| bowl* | 50.0 | 50.0 | 50.0 | 2 |",
        "| MEAN | 75.0 | 70.0 | 50.0 | 4 |",
    ]


def test_per_object_table_as_csv_parses_back_to_the_same_numbers():
    text = table_to_csv(per_object_table(crafted_records()))  # no diameters: 0.1d is "-"
    rows = list(csv.DictReader(io.StringIO(text)))
    assert [r["object"] for r in rows] == ["cracker_box", "bowl*", "MEAN"]
    assert [r["obj_id"] for r in rows] == ["2", "13", ""]
    assert [float(r["auc_add_s_pct"]) for r in rows] == [90.0, 50.0, 70.0]
    assert [r["add_s_01d_pct"] for r in rows] == ["-", "-", "-"]


def test_per_object_table_needs_a_diameter_for_every_object_it_scores():
    with pytest.raises(ValueError, match="obj_id 13"):
        per_object_table(crafted_records(), diameters={2: 0.3})
    with pytest.raises(ValueError, match="at least one"):
        per_object_table([])


def test_unknown_object_ids_get_a_numbered_name():
    (row, _) = per_object_table([rec(42, 0.0, 0.0)])
    assert row.name == "obj_000042"


# ---- BOP results CSV ------------------------------------------------------------------------


def test_bop_results_csv_round_trips_and_stores_translations_in_millimetres(tmp_path):
    R = rot([1, 2, 3], 33)
    ests = [
        PoseEstimate(48, 1, 13, 0.875, Pose(R, np.array([0.01, -0.02, 0.7531])), 0.017),
        PoseEstimate(48, 1, 2, 1.0, Pose(I3, np.array([0.0, 0.0, 1.0]))),  # time unknown
    ]
    path = tmp_path / "t6d_ycbv-test.csv"
    save_bop_results(path, ests)
    lines = path.read_text().splitlines()
    assert lines[0] == "scene_id,im_id,obj_id,score,R,t,time"
    assert lines[2] == "48,1,2,1.0,1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0,0.0 0.0 1000.0,-1"
    assert [float(x) for x in lines[1].split(",")[4].split()] == R.reshape(-1).tolist()
    back = load_bop_results(path)
    assert len(back) == 2
    for a, b in zip(ests, back):
        assert (a.scene_id, a.im_id, a.obj_id, a.score, a.time) == (
            b.scene_id, b.im_id, b.obj_id, b.score, b.time,
        )
        np.testing.assert_array_equal(a.T_cam_obj.R, b.T_cam_obj.R)
        np.testing.assert_allclose(a.T_cam_obj.t, b.T_cam_obj.t, rtol=1e-15, atol=1e-18)


def test_loading_bop_results_rejects_a_line_without_seven_fields(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("scene_id,im_id,obj_id,score,R,t,time\n1,2,3,0.5,1 0 0 0 1 0 0 0 1,0 0 1\n")
    with pytest.raises(ValueError, match="line 2: 6 comma-separated fields, expected 7"):
        load_bop_results(path)


def test_metrics_modules_import_without_torch():
    code = "import sys, t6d.metrics, t6d.pose_table; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
