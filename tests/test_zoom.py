"""The zoom-in pass's virtual camera (t6d.zoom): crops, their intrinsics, and poses through them."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.camera import YCBV_INTRINSICS
from sim.pose import Pose
from t6d.camera_transfer import scaled_intrinsics, transfer_pose
from t6d.zoom import ZoomConfig, crop_around, network_target

K = YCBV_INTRINSICS.K
NET = (120, 160)


def _blob(shape, uv, sigma=1.5):
    """A float image with a Gaussian blob centred at the subpixel (u, v) (pixel centres at integers)."""
    v, u = np.mgrid[0:shape[0], 0:shape[1]]
    return np.exp(-((u - uv[0]) ** 2 + (v - uv[1]) ** 2) / (2 * sigma ** 2))


def _centroid(img):
    v, u = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    return np.array([(u * img).sum() / img.sum(), (v * img).sum() / img.sum()])


@pytest.mark.parametrize("point, box", [
    ([0.02, -0.01, 0.8], (300, 200, 360, 250)),  # an object ~60 px wide: the crop enlarges 1.6x
    ([-0.10, 0.05, 0.6], (100, 280, 180, 350)),
    ([0.0, 0.02, 0.7], (200, 100, 420, 330)),  # larger than the crop at the image's resolution: shrunk, fitted whole
])
def test_a_known_point_lands_in_the_crop_where_the_crops_camera_projects_it(point, box):
    point = np.asarray(point)
    uv = (K @ point)[:2] / point[2]
    full = _blob((480, 640), uv)
    crop = crop_around(np.array(box, float), K, NET)
    img = crop.image((np.dstack([full] * 3) * 255).astype(np.uint8)).astype(np.float64)[..., 0]
    expected = (crop.K @ point)[:2] / point[2]
    assert 0 <= expected[0] < NET[1] and 0 <= expected[1] < NET[0]
    assert np.allclose(_centroid(img), expected, atol=0.15 / min(crop.A[0, 0], 1.0))
    # the box fills the configured share of the crop's larger side
    b = crop.box(np.array(box, float))
    assert max((b[2] - b[0]) / NET[1], (b[3] - b[1]) / NET[0]) == pytest.approx(ZoomConfig().share)


def test_a_pose_predicted_in_the_crops_camera_converts_back_to_the_full_camera_exactly():
    rng = np.random.default_rng(0)
    K_net = scaled_intrinsics(K, (480, 640), NET)  # what the network learned, at its input size
    for seed in range(10):
        T = Pose(Rotation.random(random_state=seed).as_matrix(), [*rng.uniform(-0.1, 0.1, 2), rng.uniform(0.6, 1.1)])
        uv = (K @ T.t)[:2] / T.t[2]
        crop = crop_around(np.array([uv[0] - 30, uv[1] - 25, uv[0] + 30, uv[1] + 25]), K, NET,
                           rng=np.random.default_rng(seed))
        target = network_target(T, crop.K, K_net)  # what the network is trained to answer on the crop
        back = transfer_pose(target, K_net, crop.K)
        assert np.allclose(back.as_matrix(), T.as_matrix(), atol=1e-9)
        assert target.t[2] < T.t[2]  # the object looks nearer in the enlarging crop


def test_the_resize_of_the_network_input_scales_the_intrinsics_as_its_bilinear_resampling_does():
    import torch
    import torch.nn.functional as F

    point = np.array([0.03, 0.02, 0.7])
    uv = (K @ point)[:2] / point[2]
    full = torch.from_numpy(_blob((480, 640), uv, sigma=6.0))[None, None]
    small = F.interpolate(full, size=NET, mode="bilinear", antialias=True, align_corners=False)[0, 0].numpy()
    K_small = scaled_intrinsics(K, (480, 640), NET)
    assert np.allclose(_centroid(small), (K_small @ point)[:2] / point[2], atol=0.05)


def test_zoomed_training_items_are_crops_whose_targets_the_network_answers_in_its_own_camera(tiny_bop_dataset):
    from conftest import TINY_BOP_OBJ_IDS
    from t6d.dataset import BopPoseDataset
    from t6d.models.t6d_direct import IMAGENET_MEAN, IMAGENET_STD
    import torch

    root, split = tiny_bop_dataset
    size = (60, 80)
    plain = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, min_visib_fract=0.0, input_size=size)
    zoomed = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, min_visib_fract=0.0, input_size=size, zoom=ZoomConfig(),
                            zoom_probability=1.0, seed=3)
    off = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, min_visib_fract=0.0, input_size=size, zoom=ZoomConfig(),
                         zoom_probability=0.0)
    x0, t0, _ = plain[0]
    x1, t1, _ = off[0]
    assert torch.equal(x0, x1) and torch.equal(t0.translation, t1.translation)  # off: the items as they were
    checked = 0
    for i in range(len(zoomed)):
        x, target, _ = zoomed[i]
        assert x.shape == (3, *size)
        item = zoomed.items[i]
        K_net = scaled_intrinsics(item.K, zoomed.image_size, size)
        for k in range(len(target.labels)):
            t = target.translation[k].double().numpy()
            uv = (K_net @ t)[:2] / t[2]  # where the network's camera puts the object's origin in the crop
            cx, cy, w, h = (target.boxes[k].double().numpy() * [size[1], size[0], size[1], size[0]])
            if w > 8 and h > 8 and 0 < cx - w / 2 and cx + w / 2 < size[1] and 0 < cy - h / 2 and cy + h / 2 < size[0]:
                assert abs(uv[0] - cx) < w and abs(uv[1] - cy) < h  # the stand-ins' origins lie inside them
                checked += 1
        # the crop enlarges: the zoomed targets look nearer than the objects are
        assert all(target.translation[:, 2] <= torch.from_numpy(item.t[:, 2]).max() + 1e-6)
        img = (x * torch.tensor(IMAGENET_STD)[:, None, None] + torch.tensor(IMAGENET_MEAN)[:, None, None])
        assert 0 <= float(img.min()) and float(img.max()) <= 1 + 1e-5
    assert checked >= 3


def _fake_network(crop_pose, zoom_crops: dict | None = None):
    """A stand-in network trained on ``zoom_crops`` (default: ``ZoomConfig()``'s): the first pass
    finds one object; on a crop it answers ``crop_pose`` (or nothing)."""
    from model_helpers import FakeNetwork
    from t6d.detection import Detection

    def answer(images):
        if isinstance(images, np.ndarray):
            return [[Detection(4, 0.9, Pose(np.eye(3), [0.0, 0.0, 0.8]), np.array([300.0, 220.0, 340.0, 260.0]))]]
        assert tuple(images.shape[-2:]) == NET
        return [[Detection(4, 0.7, crop_pose, np.zeros(4))] if crop_pose is not None else []
                for _ in range(images.shape[0])]

    return FakeNetwork(answer, dataclasses.asdict(ZoomConfig()) if zoom_crops is None else zoom_crops)


def test_the_zoom_pass_takes_each_pose_from_its_crop_in_the_crops_camera():
    from t6d.estimators import T6DEstimator

    rgb = np.zeros((480, 640, 3), np.uint8)
    P = Pose(Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix(), [0.01, -0.02, 0.5])
    est = T6DEstimator(_fake_network(P), score_threshold=0.5, zoom=True, num_threads=None)
    (d,) = est.estimate(rgb, None, K)
    crop = crop_around(np.array([300.0, 220.0, 340.0, 260.0]), K, NET)
    expected = transfer_pose(P, scaled_intrinsics(K, (480, 640), NET), crop.K)
    assert np.allclose(d.T_cam_obj.as_matrix(), expected.as_matrix())
    assert d.score == 0.9 and np.allclose(d.box_xyxy, [300, 220, 340, 260])  # the first pass's
    (d,) = T6DEstimator(_fake_network(None), zoom=True, num_threads=None).estimate(rgb, None, K)
    assert np.allclose(d.t, [0.0, 0.0, 0.8])  # nothing in the crop: the first pass's pose


def test_the_zoom_pass_makes_the_crops_the_model_was_trained_on_and_refuses_a_model_never_trained_on_any():
    """``zoom=True`` crops as the checkpoint's ``zoom_crops`` record (here share 0.4, not the
    default 0.6); an explicit ``ZoomConfig`` is used as given; a model trained without crops (the
    record empty) is refused with one line, as ``t6d+zoom`` in the benchmark."""
    from t6d.errors import T6DError
    from t6d.estimators import T6DEstimator, make_estimator

    rgb = np.zeros((480, 640, 3), np.uint8)
    box = np.array([300.0, 220.0, 340.0, 260.0])
    P = Pose(Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix(), [0.01, -0.02, 0.5])
    K_net = scaled_intrinsics(K, (480, 640), NET)
    trained = dataclasses.asdict(ZoomConfig(share=0.4))
    for zoom, share in ((True, 0.4), (ZoomConfig(share=0.8), 0.8)):
        est = T6DEstimator(_fake_network(P, trained), zoom=zoom, num_threads=None)
        assert est.zoom.share == share
        (d,) = est.estimate(rgb, None, K)
        expected = transfer_pose(P, K_net, crop_around(box, K, NET, ZoomConfig(share=share)).K)
        assert np.allclose(d.T_cam_obj.as_matrix(), expected.as_matrix())
    assert np.isclose(crop_around(box, K, NET, ZoomConfig(share=0.4)).A[0, 0], 0.4 * 120 / 40)
    for zoom in (True, ZoomConfig()):
        with pytest.raises(T6DError, match=r"needs a model trained on zoom crops .*: use t6d$"):
            T6DEstimator(_fake_network(P, {}), zoom=zoom, num_threads=None)
    with pytest.raises(T6DError, match="needs a model trained on zoom crops"):
        make_estimator("t6d+zoom", model=_fake_network(P, {}), num_threads=None)
    assert T6DEstimator(_fake_network(P, {}), zoom=False, num_threads=None).zoom is None


def test_t6d_plus_zoom_is_a_name_of_the_grammar_and_a_label_of_the_benchmark():
    from benchmark.grid import estimator_specs
    from t6d.estimators import parse_estimator_name

    n = parse_estimator_name("t6d+zoom+depth")
    assert (n.kind, n.zoom, n.refine, str(n)) == ("t6d", True, "depth", "t6d+zoom+depth")
    with pytest.raises(ValueError, match="zoom-in pass"):
        type(n)("noisy", zoom=True)
    specs = estimator_specs((), checkpoint="c.safetensors", names=("t6d", "t6d+zoom", "t6d+zoom+depth"))
    assert [s.label for s in specs] == ["oracle", "t6d", "t6d+zoom", "t6d+zoom+depth"]
    assert specs[2].name == "t6d+zoom" and specs[3].name == "t6d+zoom+depth"


def test_bench_refuses_t6d_plus_zoom_with_a_checkpoint_never_trained_on_crops_before_any_episode(tmp_path, capsys):
    """``t6d bench --estimator oracle,t6d+zoom`` with such a checkpoint: one line, exit 2, and no
    records (the refusal used to come from the worker, after the oracle's episodes were written)."""
    import torch

    from cli.main import main
    from t6d.checkpoint import save_model
    from t6d.models import build_model
    from model_helpers import tiny_config

    torch.manual_seed(0)
    checkpoint = save_model(build_model(tiny_config(num_classes=1, obj_ids=(4,), input_size=(120, 160))),
                            tmp_path / "tiny.safetensors")
    out = tmp_path / "bench"
    assert main(["bench", "--estimator", "oracle,t6d+zoom", "--objects", "4", "--seeds", "1", "--workers", "1",
                 "--no-progress", "--checkpoint", str(checkpoint), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["t6d bench: the zoom-in pass (t6d+zoom) needs a model trained on zoom crops (t6d train with "
                   "zoom_probability > 0); this one was not (its config's zoom_crops is empty): use t6d"]
    assert not (out / "records.jsonl").exists()
