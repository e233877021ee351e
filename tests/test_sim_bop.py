"""BOP writer -> reader round trip, and clear errors on malformed BOP folders."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim.bop import DEPTH_SCALE_MM, BopDataset, bbox_xywh_to_xyxy, write_models
from sim.units import m_to_mm, mm_to_m
from sim.errors import BopFormatError
from sim.generate import GenerateConfig, prepare_output, render_scene, write_scene
from sim.objects import ObjectLibrary
from sim.scene import SceneConfig


@pytest.fixture(scope="module")
def written(tmp_path_factory, standin_library):
    out = tmp_path_factory.mktemp("bop")
    config = GenerateConfig(images_per_scene=2, seed=7, shadows=False, scene=SceneConfig(n_objects=(3, 4)))
    split_dir, done = prepare_output(out, standin_library, config)
    assert done == set()
    write_scene(standin_library, split_dir, 0, config)
    frames, _ = render_scene(standin_library, 0, config)  # the same scene again (same seed)
    return out, config, frames


def test_mm_conversion_is_exact_both_ways():
    x = np.array([0.1234567, -2.0, 0.0])
    np.testing.assert_allclose(mm_to_m(m_to_mm(x)), x, rtol=0, atol=1e-15)
    assert m_to_mm(1.0) == 1000.0


def test_bop_box_to_xyxy_is_the_tight_exclusive_box_of_the_mask():
    from sim.render import mask_bbox

    rng = np.random.default_rng(0)
    for _ in range(20):
        m = np.zeros((30, 40), bool)
        y, x = rng.integers(0, 30), rng.integers(0, 40)
        m[y:y + rng.integers(1, 8), x:x + rng.integers(1, 8)] = True
        m[rng.integers(0, 30), rng.integers(0, 40)] = True
        x0, y0, x1, y1 = bbox_xywh_to_xyxy(mask_bbox(m))
        assert m[y0:y1, x0:x1].sum() == m.sum()  # covers every pixel
        assert m[y0].any() and m[y1 - 1].any() and m[:, x0].any() and m[:, x1 - 1].any()  # and is tight
    assert bbox_xywh_to_xyxy((5, 6, 0, 0)) == (5, 6, 6, 7)  # one pixel
    assert bbox_xywh_to_xyxy((-1, -1, -1, -1)) is None  # BOP's empty box


def test_write_then_read_gives_the_same_poses_K_and_masks(written):
    out, config, frames = written
    ds = BopDataset(out, config.split)
    assert ds.scene_ids == [0] and ds.image_ids(0) == [0, 1] and len(ds) == 2
    cam = ds.camera()
    assert cam == config.intrinsics
    for im_id, frame in enumerate(frames):
        image = ds.image(0, im_id)
        np.testing.assert_allclose(image.K, frame.K, atol=1e-12)
        np.testing.assert_allclose(image.T_cam_world.as_matrix(), frame.T_world_cam.inverse().as_matrix(), atol=1e-9)
        assert len(image.objects) == len(frame.objects)
        for gt_read, gt in zip(image.objects, frame.objects):
            assert gt_read.obj_id == gt.obj_id
            np.testing.assert_allclose(gt_read.T_cam_obj.R, gt.T_cam_obj.R, atol=1e-12)
            np.testing.assert_allclose(gt_read.T_cam_obj.t, gt.T_cam_obj.t, atol=1e-12)
            assert np.array_equal(gt_read.mask(), gt.mask)
            assert np.array_equal(gt_read.mask_visib(), gt.mask_visib)
            assert gt_read.bbox_obj == gt.bbox_obj and gt_read.bbox_visib == gt.bbox_visib
            assert gt_read.px_count_visib == gt.px_count_visib
            assert gt_read.visib_fract == pytest.approx(gt.visib_fract)
        assert np.array_equal(image.rgb(), frame.rgb)
        depth = image.depth()
        assert depth.dtype == np.float32
        assert np.abs(depth - frame.depth).max() <= 0.5 * DEPTH_SCALE_MM / 1000 + 1e-6  # half a 0.1 mm step


def test_written_files_follow_the_bop_layout(written):
    out, config, _ = written
    scene = out / config.split / "000000"
    cam = json.loads((scene / "scene_camera.json").read_text())["0"]
    assert len(cam["cam_K"]) == 9 and cam["depth_scale"] == DEPTH_SCALE_MM
    gt = json.loads((scene / "scene_gt.json").read_text())["0"][0]
    assert set(gt) == {"cam_R_m2c", "cam_t_m2c", "obj_id"} and len(gt["cam_R_m2c"]) == 9
    assert 100 < np.linalg.norm(gt["cam_t_m2c"]) < 5000, "translations are in mm"
    info = json.loads((scene / "scene_gt_info.json").read_text())["0"][0]
    assert set(info) == {"bbox_obj", "bbox_visib", "px_count_all", "px_count_valid", "px_count_visib", "visib_fract"}
    assert (scene / "rgb" / "000000.png").is_file() and (scene / "mask_visib" / "000001_000000.png").is_file()
    import cv2

    assert cv2.imread(str(scene / "depth" / "000000.png"), cv2.IMREAD_ANYDEPTH).dtype == np.uint16
    models = json.loads((out / "models" / "models_info.json").read_text())
    assert len(models) == 10 and set(models["1"]) >= {"diameter", "min_x", "size_x"}


def test_written_models_reload_in_mm_as_the_same_library(written, standin_library):
    out, _, _ = written
    lib = ObjectLibrary.load(out / "models")
    assert lib.obj_ids == standin_library.obj_ids
    for a, b in zip(lib, standin_library):
        assert a.diameter == pytest.approx(b.diameter, abs=1e-9)
        np.testing.assert_allclose(a.mesh.bounds, b.mesh.bounds, atol=1e-9)
        assert a.symmetric == b.symmetric


def test_missing_split_names_the_folder(tmp_path):
    with pytest.raises(BopFormatError, match="train_synt"):
        BopDataset(tmp_path, "train_synt")


def test_malformed_scene_gt_names_the_file(written, tmp_path):
    import shutil

    out, config, _ = written
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    path = copy / config.split / "000000" / "scene_gt.json"
    path.write_text("{not json")
    with pytest.raises(BopFormatError, match="scene_gt.json"):
        BopDataset(copy, config.split).image(0, 0)
    path.write_text(json.dumps({"0": [{"cam_R_m2c": [1, 0, 0], "cam_t_m2c": [0, 0, 1], "obj_id": 1}]}))
    with pytest.raises(BopFormatError, match=r"scene_gt.json.*cam_R_m2c"):
        BopDataset(copy, config.split).image(0, 0)


@pytest.mark.ycb
def test_textured_models_written_as_bop_reload_and_render_the_same(ycb_library, tmp_path, monkeypatch):
    """YCB-V objects -> BOP ply (mm, UVs, PNG) -> ObjectLibrary -> MuJoCo renders the same image."""
    from sim.collision import CollisionSettings
    from sim.pose import Pose
    from sim.render import SceneRenderer
    from sim.scene import build_scene, random_rotation
    from sim.camera import look_at

    monkeypatch.setenv("T6D_CACHE_DIR", str(tmp_path / "cache"))
    subset = ycb_library.subset([21, 6])
    write_models(tmp_path / "models", subset)
    assert (tmp_path / "models" / "obj_000021.png").is_file()
    reloaded = ObjectLibrary.load(tmp_path / "models")
    images = []
    for lib in (subset, reloaded):
        obj = lib.by_id(21)
        assert obj.texture_path is not None and obj.mesh_path.suffix == ".obj"
        rng = np.random.default_rng(0)
        config = SceneConfig(collision=CollisionSettings(method="hull"))
        T = Pose(random_rotation(rng), [0.0, 0.0, 0.6])
        scene = build_scene(lib, rng, config, obj_ids=[21], poses=[T])
        scene.set_camera(look_at([0.3, -0.3, 0.9], T.t))
        with SceneRenderer(scene, shadows=False) as r:
            frame = r.render()
        images.append(frame)
        np.testing.assert_allclose(obj.points, subset.by_id(21).points, atol=1e-6)
    a, b = images
    m = a.objects[0].mask_visib
    assert m.sum() > 1000 and np.array_equal(m, b.objects[0].mask_visib)
    diff = np.abs(a.rgb[m].astype(int) - b.rgb[m].astype(int)).mean()
    assert diff < 2.0, f"texture differs after the BOP round trip: mean |dRGB| {diff:.2f}"
