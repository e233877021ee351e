"""Structured noise families (#13 part 1): each produces the error components it promises, and
every record carries the split (along / across the ray, rotation axis in the object frame, pads)."""

import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from benchmark.grid import EpisodeSpec, EstimatorSpec, estimator_specs
from benchmark.scenarios.single import SingleObject
from sim.pose import Pose
from t6d.detection import Detection
from t6d.estimators import NOISE_FAMILIES, StructuredNoiseEstimator, make_estimator, parse_noise_family
from t6d.metrics import PoseErrors, rotation_error_axis_obj, translation_error_split

RGB, K = np.zeros((48, 64, 3), np.uint8), np.eye(3)
PTS = np.random.default_rng(1).uniform(-0.05, 0.05, (200, 3))


def _truth(seed=0):
    rng = np.random.default_rng(seed)
    R = Rotation.random(random_state=seed).as_matrix()
    t = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0.6, 1.1)])
    return Pose(R, t)


def _grasp(seed=0):
    """A pinch frame in the object frame, off the origin (so the pivot matters)."""
    return Pose(Rotation.random(random_state=100 + seed).as_matrix(), np.array([0.02, -0.01, 0.04]))


def _estimate(family, level, seed, T_gt, grasp=None):
    est = StructuredNoiseEstimator(family, level)
    est.reset(seed)
    est.set_ground_truth([Detection(7, 1.0, T_gt)])
    if grasp is not None:
        est.set_reference_grasp(7, grasp)
    (d,) = est.estimate(RGB, None, K)
    return d.T_cam_obj


@pytest.mark.parametrize("seed", range(8))
def test_along_ray_noise_leaves_the_lateral_error_zero(seed):
    T_gt = _truth(seed)
    T = _estimate("ray", 12.0, seed, T_gt)
    along, lateral = translation_error_split(T.t, T_gt.t)
    assert abs(abs(along) - 0.012) < 1e-12 and lateral < 1e-12
    assert np.allclose(T.R, T_gt.R)


@pytest.mark.parametrize("seed", range(8))
def test_lateral_noise_leaves_the_along_ray_error_zero(seed):
    T_gt = _truth(seed)
    T = _estimate("lateral", 7.0, seed, T_gt)
    along, lateral = translation_error_split(T.t, T_gt.t)
    assert abs(along) < 1e-12 and abs(lateral - 0.007) < 1e-12


def test_the_signs_and_directions_are_drawn_and_seeded():
    T_gt = _truth(0)
    signs = {np.sign(translation_error_split(_estimate("ray", 5.0, s, T_gt).t, T_gt.t)[0]) for s in range(20)}
    assert signs == {-1.0, 1.0}
    assert _estimate("lateral", 5.0, 3, T_gt) .t.tolist() == _estimate("lateral", 5.0, 3, T_gt).t.tolist()
    assert not np.allclose(_estimate("lateral", 5.0, 3, T_gt).t, _estimate("lateral", 5.0, 4, T_gt).t)


@pytest.mark.parametrize("family,axis", [("rot_x", 0), ("rot_y", 1), ("rot_z", 2)])
def test_model_axis_rotation_turns_about_that_axis_only(family, axis):
    T_gt = _truth(2)
    T = _estimate(family, 25.0, 5, T_gt)
    e = PoseErrors.between(T, T_gt, PTS)
    assert abs(e.rot_err_deg - 25.0) < 1e-9 and e.trans_err < 1e-12
    assert np.allclose(np.abs(e.rot_axis_obj), np.eye(3)[axis], atol=1e-9)


@pytest.mark.parametrize("family,column", [("rot_close", 0), ("rot_approach", 2)])
def test_grasp_axis_rotation_turns_about_the_grasp_axis_through_its_centre(family, column):
    T_gt, G = _truth(3), _grasp(3)
    T = _estimate(family, 30.0, 1, T_gt, G)
    e = PoseErrors.between(T, T_gt, PTS)
    assert abs(e.rot_err_deg - 30.0) < 1e-9
    assert abs(abs(np.asarray(e.rot_axis_obj) @ G.R[:, column]) - 1.0) < 1e-9
    # the grasp centre does not move; the object origin does (it is off the axis)
    assert np.allclose(T.R @ G.t + T.t, T_gt.R @ G.t + T_gt.t, atol=1e-12)
    assert e.trans_err > 1e-3
    pads = G.t + np.outer([-0.5, 0.5], G.R[:, 0]) * 0.05
    pad_err = PoseErrors.between(T, T_gt, PTS, pads).pad_err
    if family == "rot_close":
        assert pad_err < 1e-12  # a turn about the closing axis leaves the pads where they were
    else:
        assert pad_err > 1e-3


def test_a_grasp_axis_family_without_a_grasp_for_the_target_is_an_error():
    est = StructuredNoiseEstimator("rot_close", 10.0)
    est.set_ground_truth([Detection(7, 1.0, _truth(0))])
    est.set_reference_grasp(7, None)
    with pytest.raises(ValueError, match="no grasp planned"):
        est.estimate(RGB, None, K)


def test_a_combination_applies_each_part_at_the_level():
    T_gt, G = _truth(4), _grasp(4)
    T = _estimate("ray+rot_close", 10.0, 2, T_gt, G)
    e = PoseErrors.between(T, T_gt, PTS)
    assert abs(e.rot_err_deg - 10.0) < 1e-9 and e.trans_err > 0.009


def test_family_names_are_checked_in_one_line():
    assert parse_noise_family("ray+rot_x") == ("ray", "rot_x")
    with pytest.raises(ValueError, match="unknown noise family 'depth'"):
        parse_noise_family("depth")
    with pytest.raises(ValueError, match="twice"):
        parse_noise_family("ray+ray")
    with pytest.raises(ValueError, match="level"):
        StructuredNoiseEstimator("ray", float("nan"))


def test_the_rotation_axis_is_in_the_object_frame():
    R_gt = _truth(5).R
    R_est = R_gt @ Rotation.from_rotvec([0.0, 0.3, 0.0]).as_matrix()
    assert np.allclose(rotation_error_axis_obj(R_est, R_gt), [0.0, 1.0, 0.0])
    assert np.isnan(rotation_error_axis_obj(R_gt, R_gt)).all()


def test_family_and_level_are_part_of_the_label_key_and_record():
    specs = estimator_specs((("ray", 10.0), ("rot_close", 20.0), (10.0, 0.0)), names=("noisy",))
    labels = [s.label for s in specs]
    assert labels == ["oracle", "noise ray 10mm", "noise rot_close 20deg", "noise t10mm r0deg"]
    keys = {EpisodeSpec(s, SingleObject(4), 0).key for s in specs}
    assert len(keys) == 4
    assert specs[1].noise == ("ray", 10.0) and specs[3].noise == ("iso_t", 10.0) and specs[0].noise == ("", 0.0)
    assert specs[1].name == "structured"
    round_trip = EpisodeSpec.from_dict(json.loads(json.dumps(EpisodeSpec(specs[2], SingleObject(4), 0).to_dict())))
    assert round_trip.estimator == specs[2]
    with pytest.raises(ValueError):
        EstimatorSpec("oracle", family="ray")
    assert isinstance(make_estimator("structured", family="lateral", level=3.0), StructuredNoiseEstimator)
    assert set(NOISE_FAMILIES) == {"ray", "lateral", "rot_x", "rot_y", "rot_z", "rot_close", "rot_approach"}


def test_every_record_carries_the_split():
    """A real episode on the stand-ins: the ray family's record has the promised components."""
    from benchmark import worker as benchmark

    benchmark.init_worker()
    obj_id = benchmark.library().obj_ids[0]
    oracle = benchmark.run_episode(EpisodeSpec(EstimatorSpec("oracle"), SingleObject(obj_id), 0))
    ray = benchmark.run_episode(EpisodeSpec(EstimatorSpec("noisy", family="ray", level=8.0), SingleObject(obj_id), 0))
    assert oracle["trans_ray_mm"] == 0.0 and oracle["pad_err_mm"] in (0.0, None)
    assert abs(abs(ray["trans_ray_mm"]) - 8.0) < 1e-6 and ray["trans_lateral_mm"] < 1e-6
    assert ray["noise_family"] == "ray" and ray["noise_level"] == 8.0 and ray["rot_axis_obj"] is None
    if ray["pad_err_mm"] is not None:
        assert abs(ray["pad_err_mm"] - 8.0) < 1e-6  # a pure translation moves the pads by as much
    json.dumps(ray, allow_nan=False)
    assert math.isfinite(ray["trans_err_mm"])
