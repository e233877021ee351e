"""Picking the target's detection, and telling a usable pose from a broken one."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.pose import Pose
from t6d.detection import (ROTATION_TOLERANCE, Detection, nearest_rotation, pose_problem,
                           select_target_detection)

R0 = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
T_OK = Pose(R0, [0.05, -0.02, 0.8])


def test_select_picks_the_best_score_of_the_object_and_none_without_one():
    dets = [Detection(3, 0.4, T_OK), Detection(5, 0.99, T_OK), Detection(3, 0.7, T_OK), Detection(3, 0.7, T_OK)]
    assert select_target_detection(dets, 3) is dets[2]  # the first of equal scores
    assert select_target_detection(dets, 9) is None and select_target_detection([], 3) is None


def test_a_nan_score_ranks_below_every_number():
    dets = [Detection(3, float("nan"), T_OK), Detection(3, 0.01, T_OK)]
    assert select_target_detection(dets, 3) is dets[1]
    assert select_target_detection(dets[:1], 3) is dets[0]


def test_a_rotation_and_a_finite_translation_are_usable():
    assert pose_problem(T_OK) is None
    almost = R0 + 1e-4  # rounding, well within the tolerance
    assert pose_problem(Pose(almost, T_OK.t)) is None
    assert np.allclose(nearest_rotation(almost), R0, atol=1e-3)


@pytest.mark.parametrize("R, t, why", [
    (R0, [np.nan, 0.0, 0.8], "non-finite translation"),
    (R0, [0.0, np.inf, 0.8], "non-finite translation"),
    (np.full((3, 3), np.nan), [0.0, 0.0, 0.8], "non-finite rotation"),
    (np.where(np.eye(3) > 0, np.inf, 0.0), [0.0, 0.0, 0.8], "non-finite rotation"),
    (np.zeros((3, 3)), [0.0, 0.0, 0.8], "not orthonormal"),
    (np.diag([1.0, 1.0, 0.0]), [0.0, 0.0, 0.8], "not orthonormal"),  # rank-deficient
    (2.0 * R0, [0.0, 0.0, 0.8], "not orthonormal"),
    (np.diag([1.0, 1.0, -1.0]), [0.0, 0.0, 0.8], "reflection"),
    (R0, [0.0, 0.0, 1e6], "from the camera"),
])
def test_broken_poses_are_refused_with_the_reason(R, t, why):
    assert why in pose_problem(Pose(R, t))


def test_the_tolerance_is_on_the_orthonormality_error():
    shear = np.eye(3)
    shear[0, 1] = 2 * ROTATION_TOLERANCE
    assert "not orthonormal" in pose_problem(Pose(shear, [0, 0, 1]))
    shear[0, 1] = ROTATION_TOLERANCE / 4
    assert pose_problem(Pose(shear, [0, 0, 1])) is None
