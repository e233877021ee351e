"""A network's pose for an image of another camera (t6d.camera_transfer): the wrist camera's frames."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.camera import YCBV_INTRINSICS
from sim.pose import Pose
from t6d.camera_transfer import transfer_pose

K_NET = YCBV_INTRINSICS.K
K_WRIST = np.array([[390.0, 0.0, 319.5], [0.0, 390.0, 239.5], [0.0, 0.0, 1.0]])


def _pose(seed):
    rng = np.random.default_rng(seed)
    return Pose(Rotation.random(random_state=seed).as_matrix(), [*rng.uniform(-0.1, 0.1, 2), rng.uniform(0.5, 1.1)])


def test_the_same_camera_changes_nothing():
    T = _pose(0)
    assert transfer_pose(T, K_NET, K_NET) is T


@pytest.mark.parametrize("seed", range(5))
def test_the_object_stays_on_its_pixel_its_depth_scales_with_the_focal_length_its_view_of_the_ray_is_kept(seed):
    from t6d.rotation import ray_rotation
    import torch

    T = _pose(seed)
    out = transfer_pose(T, K_NET, K_WRIST)
    uv = (K_NET @ T.t)[:2] / T.t[2]
    assert np.allclose((K_WRIST @ out.t)[:2] / out.t[2], uv, atol=1e-9)
    assert out.t[2] == pytest.approx(T.t[2] * 390.0 / np.sqrt(K_NET[0, 0] * K_NET[1, 1]))
    # the rotation relative to the viewing ray (what the pixels show) is the same
    ray = lambda t: ray_rotation(torch.from_numpy(np.asarray(t, dtype=np.float64))).numpy()  # noqa: E731
    assert np.allclose(ray(out.t).T @ out.R, ray(T.t).T @ T.R, atol=1e-9)
    # and back
    back = transfer_pose(out, K_WRIST, K_NET)
    assert np.allclose(back.as_matrix(), T.as_matrix(), atol=1e-9)


def test_the_network_estimator_transfers_its_poses_to_the_frames_camera():
    import torch

    from model_helpers import tiny_config
    from t6d.estimators import T6DEstimator
    from t6d.models import build_model

    torch.manual_seed(0)
    model = build_model(tiny_config(num_classes=3, obj_ids=(4, 5, 10), input_size=(64, 80)))
    assert np.allclose(model.config.camera_matrix, K_NET)  # a checkpoint without camera_K: YCB-Video's
    est = T6DEstimator(model, score_threshold=0.0)
    rgb = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    a, b = est.estimate(rgb, None, K_NET), est.estimate(rgb, None, K_WRIST)
    assert len(a) == len(b) > 0
    for da, db in zip(a, b):
        expected = transfer_pose(da.T_cam_obj, K_NET, K_WRIST)
        if da.t[2] > 0:
            assert np.allclose(db.T_cam_obj.as_matrix(), expected.as_matrix(), atol=1e-6)


def _constant(pose):
    """A stand-in network answering one pose for any image."""
    from model_helpers import FakeNetwork
    from t6d.detection import Detection

    return FakeNetwork(lambda images: [[Detection(4, 0.9, pose, np.array([10.0, 10.0, 50.0, 40.0]))]])


def test_a_frame_of_another_size_is_compared_at_the_networks_input():
    """A 320 x 240 frame of the training camera binned 2 x 2 reaches the network as the same
    120 x 160 input as the 640 x 480 frame: the pose is the same (a transfer at the frames' own
    sizes would have put it twice as near)."""
    from t6d.camera_transfer import scaled_intrinsics
    from t6d.estimators import T6DEstimator

    P = _pose(3)
    est = T6DEstimator(_constant(P), num_threads=None)
    full = est.estimate(np.zeros((480, 640, 3), np.uint8), None, K_NET)[0]
    half = est.estimate(np.zeros((240, 320, 3), np.uint8), None, scaled_intrinsics(K_NET, (480, 640), (240, 320)))[0]
    assert np.allclose(full.T_cam_obj.as_matrix(), P.as_matrix())
    assert np.allclose(half.T_cam_obj.as_matrix(), P.as_matrix(), atol=1e-9)
    # the binned wrist image: its own focal length, compared at the input
    wrist = est.estimate(np.zeros((240, 320, 3), np.uint8), None, scaled_intrinsics(K_WRIST, (480, 640), (240, 320)))[0]
    ref = transfer_pose(P, K_NET, K_WRIST)  # the 640 x 480 wrist frame's answer
    assert np.allclose(wrist.T_cam_obj.as_matrix(), ref.as_matrix(), atol=1e-9)
