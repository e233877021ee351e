"""The frame test: ground-truth poses, K and the rendered images agree.

For an unoccluded object, the mesh projected with K and ``T_cam_obj`` covers the rendered
instance mask (IoU >= 0.95), and the rendered depth equals the posed mesh's depth (ray cast)
at the mask pixels to +-2 mm. Run on the stand-ins always and on real meshes with ``ycb``.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from sim.camera import YCBV_INTRINSICS, Intrinsics, look_at
from sim.pose import Pose
from sim.render import SceneRenderer, mask_bbox
from sim.scene import SceneConfig, build_scene
from sim.collision import CollisionSettings
from sim.scene import random_rotation


def _single_object_frame(library, obj_id, seed, intr=YCBV_INTRINSICS):
    """One object floating above the table, seen from a random viewpoint ~0.6-0.9 m away."""
    rng = np.random.default_rng(seed)
    config = SceneConfig(collision=CollisionSettings(method="hull"))
    T_world_obj = Pose(random_rotation(rng), [0.0, 0.0, config.table_top_z + 0.2])
    scene = build_scene(library, rng, config, obj_ids=[obj_id], intrinsics=intr, poses=[T_world_obj])
    el, az, d = rng.uniform(0.3, 1.2), rng.uniform(0, 2 * np.pi), rng.uniform(0.6, 0.9)
    target = T_world_obj.t + rng.uniform(-0.03, 0.03, 3)
    eye = target + d * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    scene.set_camera(look_at(eye, target))
    with SceneRenderer(scene, shadows=False) as renderer:
        frame = renderer.render()
    return scene, frame


def _projected_silhouette(mesh, T_cam_obj, intr, supersample=5):
    """Rasterise the mesh's triangles projected with K, keeping the pixels whose centre
    (integer coordinates, OpenCV) is covered. cv2 fills inclusively, so draw at 5x and sample
    the centre sub-pixel: the boundary error is 1/5 px instead of 1/2 px."""
    s = supersample
    v_cam = T_cam_obj.transform_points(mesh.vertices)  # [V, 3]
    uv_hr = intr.project(v_cam) * s + (s - 1) / 2  # [V, 2]; low-res centre u -> high-res pixel s*u + (s-1)/2
    sil = np.zeros((intr.height * s, intr.width * s), np.uint8)
    shift = 4  # sub-pixel precision for fillConvexPoly
    tris = np.round(uv_hr[mesh.faces] * (1 << shift)).astype(np.int32)  # [F, 3, 2]
    for tri in tris:  # one by one: fillPoly on many polygons fills their even-odd union
        cv2.fillConvexPoly(sil, tri, 1, lineType=cv2.LINE_8, shift=shift)
    return sil[(s - 1) // 2::s, (s - 1) // 2::s].astype(bool)


def _iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


def _mesh_depth(mesh, T_cam_obj, intr, pixels):
    """Depth [m] of the posed mesh along the rays through ``pixels`` (N, 2) (u, v); nan = miss."""
    import trimesh

    posed = trimesh.Trimesh(T_cam_obj.transform_points(mesh.vertices), mesh.faces, process=False)
    dirs = np.stack([(pixels[:, 0] - intr.cx) / intr.fx, (pixels[:, 1] - intr.cy) / intr.fy,
                     np.ones(len(pixels))], axis=1)  # [N, 3], z = 1
    locs, ray_idx, _ = posed.ray.intersects_location(np.zeros_like(dirs), dirs, multiple_hits=True)
    depth = np.full(len(pixels), np.nan)
    for z, i in zip(locs[:, 2], ray_idx):
        if np.isnan(depth[i]) or z < depth[i]:
            depth[i] = z
    return depth


def _check_frame(obj, frame, intr):
    (gt,) = frame.objects
    assert gt.obj_id == obj.obj_id
    assert gt.px_count_visib > 500, "object should be well in view"
    sil = _projected_silhouette(obj.mesh, gt.T_cam_obj, intr)
    iou = _iou(sil, gt.mask_visib)
    assert iou >= 0.95, f"{obj.name}: projected-silhouette IoU {iou:.3f} < 0.95"
    # No sub-pixel shift either (a principal point off by half a pixel would show here).
    shift = np.array(np.nonzero(sil)).mean(axis=1) - np.array(np.nonzero(gt.mask_visib)).mean(axis=1)
    assert np.abs(shift).max() < 0.25, f"{obj.name}: silhouette centroid shift {shift} px"
    # Every model point projects into the (1-px dilated) rendered mask.
    uv = np.round(intr.project(gt.T_cam_obj.transform_points(obj.points))).astype(int)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < intr.width) & (uv[:, 1] >= 0) & (uv[:, 1] < intr.height)
    dilated = cv2.dilate(gt.mask_visib.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert dilated[uv[inside, 1], uv[inside, 0]].mean() > 0.99
    # Unoccluded: the full and the visible mask are the same.
    assert gt.visib_fract > 0.99
    # Depth: interior mask pixels (3 px from the silhouette edge), 400 of them.
    interior = cv2.erode(gt.mask_visib.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    vs, us = np.nonzero(interior)
    pick = np.random.default_rng(0).choice(len(us), size=min(400, len(us)), replace=False)
    pixels = np.stack([us[pick], vs[pick]], axis=1).astype(np.float64)
    z_mesh = _mesh_depth(obj.mesh, gt.T_cam_obj, intr, pixels)
    z_render = frame.depth[vs[pick], us[pick]]
    hit = ~np.isnan(z_mesh)
    assert hit.mean() > 0.98
    err = np.abs(z_render[hit] - z_mesh[hit])
    assert err.max() < 0.002, f"{obj.name}: depth error up to {err.max() * 1000:.2f} mm"


@pytest.mark.parametrize("name,seed", [("standin_003_cracker_box", 0), ("standin_002_master_chef_can", 1),
                                       ("standin_061_foam_brick", 2)])
def test_ground_truth_pose_matches_rendered_mask_and_depth_on_standins(standin_library, name, seed):
    obj = standin_library.by_name(name)
    _, frame = _single_object_frame(standin_library, obj.obj_id, seed)
    _check_frame(obj, frame, YCBV_INTRINSICS)


def test_frames_hold_with_other_intrinsics_and_resolution(standin_library):
    intr = Intrinsics(320, 256, fx=400.0, fy=380.0, cx=150.3, cy=140.7)
    obj = standin_library.by_name("standin_004_sugar_box")
    _, frame = _single_object_frame(standin_library, obj.obj_id, 3, intr)
    assert frame.rgb.shape == (256, 320, 3) and frame.depth.shape == (256, 320)
    np.testing.assert_allclose(frame.K, intr.K)
    _check_frame(obj, frame, intr)


@pytest.mark.ycb
@pytest.mark.parametrize("name,seed", [("024_bowl", 0), ("025_mug", 1), ("035_power_drill", 2), ("011_banana", 3)])
def test_ground_truth_pose_matches_rendered_mask_and_depth_on_ycb(ycb_library, name, seed):
    obj = ycb_library.by_name(name)
    _, frame = _single_object_frame(ycb_library, obj.obj_id, seed)
    _check_frame(obj, frame, YCBV_INTRINSICS)


def test_rgb_depth_and_masks_have_the_documented_types(standin_library):
    _, frame = _single_object_frame(standin_library, 2, 4)
    assert frame.rgb.dtype == np.uint8 and frame.rgb.shape == (480, 640, 3)
    assert frame.depth.dtype == np.float32
    assert frame.instance.dtype == np.int16 and set(np.unique(frame.instance)) <= {-1, 0}
    (gt,) = frame.objects
    assert gt.bbox_obj == mask_bbox(gt.mask) and gt.bbox_visib == mask_bbox(gt.mask_visib)
    x, y, w, h = gt.bbox_visib  # BOP: covers columns x .. x + w and rows y .. y + h inclusive
    assert gt.mask_visib[y:y + h + 1, x:x + w + 1].sum() == gt.px_count_visib
    assert gt.mask_visib[y, :].any() and gt.mask_visib[y + h, :].any()
    assert gt.mask_visib[:, x].any() and gt.mask_visib[:, x + w].any()


def test_mask_bbox_is_bop_xywh_with_w_max_minus_min_and_empty_is_minus_one():
    m = np.zeros((10, 12), bool)
    assert mask_bbox(m) == (-1, -1, -1, -1)
    m[2:5, 3:9] = True  # rows 2..4, columns 3..8
    assert mask_bbox(m) == (3, 2, 5, 2)  # bop_toolkit misc.calc_2d_bbox: w = max - min
    one = np.zeros((10, 12), bool)
    one[7, 4] = True
    assert mask_bbox(one) == (4, 7, 0, 0)
    assert mask_bbox(m, offset=(12, 10)) == (-9, -8, 5, 2)


def test_full_masks_drawn_together_equal_each_object_drawn_alone(standin_library):
    """The shortcut (skip objects nothing can hide; draw non-overlapping ones in one pass)
    gives the same full silhouettes as one isolated render per object."""
    from sim.camera import sample_viewpoint

    rng = np.random.default_rng(11)
    scene = build_scene(standin_library, rng, SceneConfig(n_objects=(10, 10)))
    scene.settle()
    with SceneRenderer(scene, shadows=False) as renderer:
        for _ in range(2):
            scene.set_camera(sample_viewpoint(rng, scene.clutter_centre()))
            frame = renderer.render()
            assert any(gt.visib_fract < 0.9 for gt in frame.objects), "want some occlusion"
            for k, gt in enumerate(frame.objects):
                alone = renderer.render_full_masks([k])[k] | gt.mask_visib
                assert np.array_equal(gt.mask, alone), f"instance {k}"
                assert not (gt.mask_visib & ~gt.mask).any()
