"""``scene_gt_info.json`` as bop_toolkit computes it (scripts/calc_gt_info.py), on data written
by ``t6d generate``, re-derived here without the renderer.

bop_toolkit's rules, read from its source: boxes come from ``misc.calc_2d_bbox`` (x, y of the
top-left pixel, w = x_max - x_min, h = y_max - y_min, not clipped), ``[-1, -1, -1, -1]`` when
no pixel is visible; ``px_count_all`` and ``bbox_obj`` come from the object rendered alone on
a canvas 3x the image size with the principal point shifted by the image size, so they cover
the part cut off by the border; ``px_count_valid`` counts the in-image silhouette pixels with
depth > 0; ``visib_fract = px_count_visib / px_count_all``.

The reference silhouette here is the mesh from ``models/obj_*.ply`` posed with
``scene_gt.json`` and projected with ``scene_camera.json``'s K, its triangles filled on that
canvas (5x supersampled, pixel centres sampled): no MuJoCo, no ``sim.render``.
"""

from __future__ import annotations

import json
import os

import cv2
import numpy as np
import pytest

from sim.camera import YCBV_INTRINSICS, look_at, shifted_mujoco_camera
from sim.render import SceneRenderer
from sim.scene import SceneConfig, build_scene
from cli.main import main

_W, _H = YCBV_INTRINSICS.width, YCBV_INTRINSICS.height


def _canvas_silhouette(vertices_mm, faces, R, t_mm, K, width, height, s=5):
    """Pixels of bop_toolkit's (3H, 3W) canvas (image pixel (u, v) at canvas (u + W, v + H))
    whose centre the projected triangles cover. Returns (xs, ys) in image pixel coordinates
    (may be negative or >= W, H), only the part on the canvas."""
    p = vertices_mm @ np.asarray(R).T + np.asarray(t_mm)  # [V, 3] camera frame [mm]
    assert (p[:, 2] > 1.0).all(), "the reference rasteriser needs the whole object in front"
    uv = np.stack([K[0, 0] * p[:, 0] / p[:, 2] + K[0, 2] + width,
                   K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2] + height], axis=1)  # [V, 2] canvas px
    x0, y0 = np.maximum(np.floor(uv.min(axis=0)).astype(int) - 1, 0)
    x1, y1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int) + 2, [3 * width, 3 * height])
    if x1 <= x0 or y1 <= y0:
        return np.zeros(0, int), np.zeros(0, int)
    hr = np.zeros(((y1 - y0) * s, (x1 - x0) * s), np.uint8)
    shift = 4  # sub-pixel bits for fillConvexPoly
    # Canvas pixel centre u is high-res pixel s * (u - x0) + (s - 1) / 2.
    tris = np.round(((uv - [x0, y0]) * s + (s - 1) / 2)[faces] * (1 << shift)).astype(np.int32)  # [F, 3, 2]
    for tri in tris:  # one at a time: fillPoly on many polygons fills their even-odd union
        cv2.fillConvexPoly(hr, tri, 1, lineType=cv2.LINE_8, shift=shift)
    ys, xs = np.nonzero(hr[(s - 1) // 2::s, (s - 1) // 2::s])
    return xs + x0 - width, ys + y0 - height


def _calc_2d_bbox(xs, ys):
    """bop_toolkit misc.calc_2d_bbox, unclipped: [x_min, y_min, x_max - x_min, y_max - y_min]."""
    return [int(xs.min()), int(ys.min()), int(xs.max() - xs.min()), int(ys.max() - ys.min())]


@pytest.fixture(scope="module", params=["standins", pytest.param("ycb", marks=pytest.mark.ycb)])
def generated(request, tmp_path_factory):
    """One scene, 2 images at 640x480 with objects cut by the image border: of the stand-ins,
    or of the real meshes (``ycb``: needs T6D_MODELS_DIR)."""
    models = os.environ.get("T6D_MODELS_DIR")
    if request.param == "ycb" and not models:
        pytest.skip("T6D_MODELS_DIR unset: no real YCB-Video meshes")
    out = tmp_path_factory.mktemp(f"gt_info_{request.param}")
    mp = pytest.MonkeyPatch()
    if request.param == "standins":
        mp.delenv("T6D_MODELS_DIR", raising=False)
    try:
        assert main(["generate", "--out", str(out), "--scenes", "1", "--images-per-scene", "2",
                     "--max-objects", "5", "--no-shadows", "--seed", "5", "--collision", "hull"]) == 0
    finally:
        mp.undo()
    return out


def _instances(out):
    import trimesh

    scene = out / "train_synt" / "000000"
    gt_all = json.loads((scene / "scene_gt.json").read_text())
    cam_all = json.loads((scene / "scene_camera.json").read_text())
    info_all = json.loads((scene / "scene_gt_info.json").read_text())
    meshes = {}
    for im in sorted(gt_all, key=int):
        K = np.reshape(cam_all[im]["cam_K"], (3, 3))
        depth = cv2.imread(str(scene / "depth" / f"{int(im):06d}.png"), cv2.IMREAD_ANYDEPTH)
        for gt_id, (gt, info) in enumerate(zip(gt_all[im], info_all[im])):
            obj_id = gt["obj_id"]
            if obj_id not in meshes:
                meshes[obj_id] = trimesh.load(out / "models" / f"obj_{obj_id:06d}.ply", process=False)
            name = f"{int(im):06d}_{gt_id:06d}.png"
            mask = cv2.imread(str(scene / "mask" / name), 0) > 127
            mask_visib = cv2.imread(str(scene / "mask_visib" / name), 0) > 127
            yield (im, gt_id), meshes[obj_id], gt, K, info, mask, mask_visib, depth


def test_gt_info_of_border_cut_objects_matches_an_independent_canvas_rasterisation(generated):
    cut = []
    for key, mesh, gt, K, info, mask, mask_visib, depth in _instances(generated):
        xs, ys = _canvas_silhouette(np.asarray(mesh.vertices), np.asarray(mesh.faces),
                                    np.reshape(gt["cam_R_m2c"], (3, 3)), gt["cam_t_m2c"], K, _W, _H)
        n_all = len(xs)
        assert n_all > 0, f"{key}: the object is not on the canvas"
        # The visible part and the in-image silhouette, from the PNGs written beside the info.
        assert info["px_count_visib"] == mask_visib.sum(), key
        assert info["px_count_valid"] == (mask & (depth > 0)).sum(), key  # calc_gt_info's definition
        vy, vx = np.nonzero(mask_visib)
        assert info["bbox_visib"] == (_calc_2d_bbox(vx, vy) if len(vx) else [-1, -1, -1, -1]), key
        # The whole silhouette, cut-off part included, against the reference rasterisation.
        tol = 0.01 * n_all + 0.6 * np.sqrt(n_all) + 5  # boundary pixels of two rasterisers
        assert abs(info["px_count_all"] - n_all) <= tol, f"{key}: px_count_all {info['px_count_all']} vs {n_all}"
        if info["px_count_visib"] > 0:
            ref = _calc_2d_bbox(xs, ys)
            assert np.abs(np.subtract(info["bbox_obj"], ref)).max() <= 1, f"{key}: bbox_obj {info['bbox_obj']} vs {ref}"
        else:
            assert info["bbox_obj"] == [-1, -1, -1, -1], key
        ref_fract = info["px_count_visib"] / n_all
        assert info["visib_fract"] == pytest.approx(ref_fract, abs=0.02), key
        assert info["visib_fract"] <= 1.0
        outside = ~((xs >= 0) & (xs < _W) & (ys >= 0) & (ys < _H))
        if outside.sum() > 0.05 * n_all:  # clearly cut by the border
            cut.append((key, info["bbox_obj"], info["px_count_all"], info["visib_fract"], ref_fract))
            x, y, w, h = info["bbox_obj"]
            assert x < 0 or y < 0 or x + w >= _W or y + h >= _H, f"{key}: bbox_obj {info['bbox_obj']} is clipped"
            assert info["px_count_all"] > mask.sum(), key
    assert len(cut) >= 2, f"want border-cut objects in the test scene, found {cut}"
    assert min(c[3] for c in cut) < 0.9, f"want a clearly truncated object: {cut}"


def test_canvas_tiles_leave_the_image_render_and_the_camera_unchanged(standin_library):
    from sim.camera import sample_viewpoint

    rng = np.random.default_rng(3)
    scene = build_scene(standin_library, rng, SceneConfig(n_objects=(6, 6)))
    scene.settle()
    scene.set_camera(sample_viewpoint(rng, scene.clutter_centre()))
    c = scene.camera_id
    intrinsic = scene.model.cam_intrinsic[c].copy()
    with SceneRenderer(scene, shadows=False, full_masks=False) as renderer:
        lean = renderer.render()  # no isolated or canvas renders
        renderer.full_masks = True
        frame = renderer.render()
        canvas = renderer.render_canvas_masks(range(6))
        assert np.array_equal(scene.model.cam_intrinsic[c], intrinsic)
        assert np.array_equal(frame.rgb, lean.rgb) and np.array_equal(frame.depth, lean.depth)
        assert np.array_equal(frame.instance, lean.instance)
        assert np.array_equal(renderer.render_rgb(), lean.rgb)
    assert any(gt.px_count_all > gt.mask.sum() for gt in frame.objects), "want an object cut by the border"
    for k, gt in enumerate(frame.objects):
        assert canvas[k].shape == (3 * _H, 3 * _W)
        assert (canvas[k][_H:2 * _H, _W:2 * _W] ^ gt.mask).sum() <= 2  # the centre tile is the image
        assert gt.px_count_all == max(canvas[k].sum() - canvas[k][_H:2 * _H, _W:2 * _W].sum() + gt.mask.sum(), 0)
        assert gt.px_count_all >= gt.mask.sum() and 0.0 <= gt.visib_fract <= 1.0


def test_shifted_camera_draws_the_neighbouring_window(standin_library):
    """A point seen at pixel (u, v) is drawn at (u + du, v + dv) inside the block, and the
    camera's compiled values come back bit for bit."""
    rng = np.random.default_rng(0)
    scene = build_scene(standin_library, rng, SceneConfig(n_objects=(3, 3)))
    scene.settle()
    centre = scene.clutter_centre()
    scene.set_camera(look_at(centre + [0.0, -0.9, 0.9], centre))
    with SceneRenderer(scene, shadows=False) as renderer:
        inst = renderer.render_instances()
        saved = scene.model.cam_intrinsic[scene.camera_id].copy()
        with shifted_mujoco_camera(scene.model, scene.camera_id, -100, 40):
            moved = renderer.render_instances()
        assert np.array_equal(scene.model.cam_intrinsic[scene.camera_id], saved)
    for k in range(3):
        a, b = np.argwhere(inst == k), np.argwhere(moved == k)  # (v, u)
        if len(a) > 2000 and a[:, 1].min() > 110 and a[:, 0].max() < _H - 50:  # fully kept after the move
            np.testing.assert_allclose(b.mean(axis=0) - a.mean(axis=0), [40, -100], atol=0.3)
            break
    else:
        pytest.fail("no object stayed in view after the move")
