"""Grasp sets from meshes: geometry invariants, the run-time filters, stable poses, the cache."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from envs.robots.geometry import OPEN_HALF_WIDTH
from envs.grasp_sets import (GraspSetConfig, RankConfig, compute_grasp_set, grasp_set_for,
                         rank_grasps)
from sim.pose import Pose


@pytest.fixture(scope="module")
def box_grasps(fast_grasp_set):
    mesh = trimesh.creation.box(extents=(0.05, 0.12, 0.08))
    return mesh, compute_grasp_set(mesh, fast_grasp_set)


def test_grasp_frames_are_rotations_and_widths_fit_the_stroke(box_grasps, fast_grasp_set):
    _, gs = box_grasps
    assert len(gs) > 50
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", gs.R, gs.R), np.broadcast_to(np.eye(3), gs.R.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(gs.R), 1.0, atol=1e-9)
    assert gs.width.max() <= fast_grasp_set.max_width + 1e-9 and 2 * OPEN_HALF_WIDTH > fast_grasp_set.max_width


def test_box_grasps_close_across_a_narrow_side(box_grasps):
    _, gs = box_grasps
    # Only the 50 mm and 80 mm sides fit under 75 mm; the closing axis is a face normal.
    closing = np.abs(gs.R[:, :, 0])
    assert np.all(closing.max(axis=1) > 0.99)
    axis = closing.argmax(axis=1)
    assert set(np.unique(axis)) <= {0, 2}
    np.testing.assert_allclose(gs.width[axis == 0], 0.05, atol=0.004)


def test_an_object_wider_than_the_stroke_has_no_grasps(fast_grasp_set):
    gs = compute_grasp_set(trimesh.creation.box(extents=(0.1, 0.1, 0.1)), fast_grasp_set)
    assert len(gs) == 0


def test_ranking_drops_grasps_from_below_and_under_the_table(box_grasps):
    mesh, gs = box_grasps
    T = Pose(np.eye(3), [0.0, 0.0, 0.04])  # box resting on z = 0
    idx, R, t, score = rank_grasps(gs, T, np.zeros(3), 0.0)
    assert 0 < len(idx) < len(gs)
    assert np.all(R[:, 2, 2] <= RankConfig().max_approach_up)
    assert np.all(np.diff(score) >= 0)
    # Best grasps come from above, near the centre of mass.
    assert R[0][2, 2] < -0.9 and np.linalg.norm(t[0][:2]) < 0.02
    # The same set under the estimate of a lifted object keeps more grasps (no table in the way).
    idx_hi, *_ = rank_grasps(gs, Pose(np.eye(3), [0, 0, 0.5]), np.zeros(3), 0.0)
    assert len(idx_hi) >= len(idx)


def test_grasp_set_is_cached_on_disk(tmp_path, monkeypatch, standin_library, fast_grasp_set):
    monkeypatch.setenv("T6D_CACHE_DIR", str(tmp_path))
    obj = standin_library.by_name("standin_061_foam_brick")
    a = grasp_set_for(obj, fast_grasp_set)
    files = list((tmp_path / "grasps").glob("*.npz"))
    assert len(files) == 1
    b = grasp_set_for(obj, fast_grasp_set)
    np.testing.assert_array_equal(a.t, b.t)


def test_stable_poses_rest_on_the_plane_and_admit_grasps(standin_library, fast_grasp_set):
    from envs.placement import admissible_stable_poses
    from sim.stable_poses import stable_poses

    obj = standin_library.by_name("standin_003_cracker_box")
    poses = stable_poses(obj)
    assert poses and abs(sum(p.probability for p in poses) - 1) < 0.2
    for p in poses:
        z = p.T_plane_obj.transform_points(obj.mesh.vertices)[:, 2]
        assert abs(z.min()) < 1e-6
    gs = compute_grasp_set(obj.mesh, fast_grasp_set)
    adm = admissible_stable_poses(obj, gs, np.zeros(3))
    # Lying flat (60 mm up) a cracker box is wider than the stroke every way; on its side it is not.
    assert 0 < len(adm) < len(poses)
    for p in adm:
        up = p.T_plane_obj.R.T @ np.array([0.0, 0.0, 1.0])  # world up in the box frame
        assert abs(up[0]) < 0.5  # never resting with the 60 mm side vertical


def test_a_can_on_its_side_is_one_stable_pose_and_admits_a_grasp(fast_grasp_set):
    """A flat can (86 mm across, 34 mm tall: wider than the stroke lying flat) has its round
    side split over the hull's facets; turns about its axis are merged into one resting pose,
    which keeps its probability (the ~1/3 of drops that end on the side) and admits grasps."""
    import trimesh

    from envs.placement import admissible_stable_poses
    from sim.object_model import ObjectModel
    from sim.stable_poses import stable_poses, z_rotation_symmetric

    mesh = trimesh.creation.cylinder(radius=0.043, height=0.034, sections=96)
    assert z_rotation_symmetric(mesh) is not None
    assert z_rotation_symmetric(trimesh.creation.box((0.05, 0.09, 0.03))) is None
    obj = ObjectModel(name="flat_can", obj_id=99, mesh=mesh, points=np.asarray(mesh.vertices), diameter=0.1,
                      symmetric=False, mass=0.17)
    poses = stable_poses(obj, 0.0)
    sides = [p for p in poses if abs(p.T_plane_obj.R[2, 2]) < 0.1]  # model z horizontal
    assert len(sides) == 1 and sides[0].probability > 0.15
    assert len(poses) == 3 and abs(sum(p.probability for p in poses) - 1) < 1e-6
    adm = admissible_stable_poses(obj, compute_grasp_set(mesh, fast_grasp_set), np.zeros(3))
    assert [abs(p.T_plane_obj.R[2, 2]) < 0.1 for p in adm] == [True]


def _thin_walled_mug(ro=0.041, wall=0.0012, h=0.08, lip=0.003, base=0.006):
    """A stand-in 025_mug: a 1.2 mm wall (82 mm across: wider than the stroke), a rounded
    lip bead 3 mm proud of the wall at the rim, a closed base and a handle (three boxes)."""
    a = np.linspace(-np.pi / 2, np.pi / 2, 9)
    bead = np.c_[ro + lip * np.cos(a), h - 0.65 * lip + 0.65 * lip * np.sin(a)]
    profile = np.vstack([[0, 0], [ro - 0.004, 0], [ro, 0.004], [ro, h - 1.3 * lip], bead[1:],
                         [ro - wall, h], [ro - wall, base], [0, base]])
    parts = [trimesh.creation.revolve(profile, sections=64)]
    for ext, c in [((0.006, 0.012, 0.05), (ro + 0.016, 0, 0.04)), ((0.018, 0.012, 0.006), (ro + 0.007, 0, 0.062)),
                   ((0.018, 0.012, 0.006), (ro + 0.007, 0, 0.018))]:
        b = trimesh.creation.box(extents=ext)
        b.apply_translation(c)
        parts.append(b)
    return trimesh.util.concatenate(parts)


def test_a_thin_walled_mug_has_rim_grasps_from_above_that_admit_it_upright():
    """The outer pad on a mug's rim presses its lip bead, whose normals fan up and down around
    the closing axis: few lie in the cone one by one, but their resultant does (v9). The v8
    test (>= 1/4 of the touched normals in the cone) left 025_mug 3 grasps and no pose."""
    from envs.placement import admissible_stable_poses
    from sim.object_model import ObjectModel

    mesh = _thin_walled_mug()
    cfg = GraspSetConfig(n_samples=1500, max_pairs=120, n_approach=8, n_cloud=4000)
    gs = compute_grasp_set(mesh, cfg)
    rim = (np.abs(gs.R[:, 2, 0]) < 0.3) & (gs.R[:, 2, 2] < -0.7) & (gs.width < 0.015) & (gs.t[:, 2] > 0.05)
    assert rim.sum() >= 30  # v8: 18 of 40 grasps
    obj = ObjectModel(name="thin_mug", obj_id=98, mesh=mesh, points=np.asarray(mesh.vertices), diameter=0.11,
                      symmetric=False, mass=0.12)
    upright = Pose(np.eye(3), np.zeros(3))
    from sim.stable_poses import StablePose

    assert admissible_stable_poses(obj, gs, np.array([0.0, 0.0, 0.03]), poses=[StablePose(upright, 1.0)])


def test_a_pad_holds_on_a_bead_but_not_on_a_shoulder():
    from envs.grasp_sets import _resultant_in_cone

    cos_cone = float(np.cos(np.arctan(GraspSetConfig().contact_mu)))
    # A bead the cloud touched only on its flanks: no normal within the 26.6 deg cone one by one
    # (the v8 test rejected it), but they push along the axis together.
    ang = np.radians([-70, -50, -35, 35, 50, 70])

    def ok(normals):
        touch = np.ones((1, len(normals)), dtype=bool)
        return bool(_resultant_in_cone(np.asarray(normals, dtype=float), np.eye(3)[None], touch, cos_cone)[0])

    bead = np.c_[np.cos(ang), np.zeros(6), np.sin(ang)]
    assert ok(bead) and ok(bead * np.array([[-1.0], [1], [1], [-1], [1], [-1]]))  # flipped faces
    shoulder = np.tile([np.cos(np.radians(35)), 0.0, np.sin(np.radians(35))], (6, 1))  # tilted one way: slips
    assert not ok(shoulder)
    tangent = np.c_[np.tile([0.02, -0.02, 0.02], 3), np.zeros(9), np.ones(9)]  # face along the axis
    assert not ok(tangent) and not ok(np.zeros((4, 3)))  # unknown normals (hull vertices) never hold


def test_an_object_without_grasps_is_cached_and_reported_once_per_process(tmp_path, monkeypatch, caplog,
                                                                           standin_library, fast_grasp_set):
    """The verdict "no grasp set" lands in the disk cache like a set (no worker computes it again),
    and the run's one warning per object is given once, also when a worker was told of it."""
    import logging

    from envs import grasp_sets
    from envs.errors import GraspSetError
    from sim.object_model import ObjectModel

    monkeypatch.setenv("T6D_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(grasp_sets, "_REPORTED_UNGRASPABLE", set())
    mesh = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    cube = ObjectModel(name="wide_cube", obj_id=97, mesh=mesh, points=np.asarray(mesh.vertices), diameter=0.17,
                       symmetric=False, mass=0.3)
    brick = standin_library.by_name("standin_061_foam_brick")
    with caplog.at_level(logging.WARNING, logger="envs.grasp_sets"):
        assert grasp_sets.ungraspable_objects([cube, brick], fast_grasp_set) == ["wide_cube"]
        assert grasp_sets.ungraspable_objects([cube], fast_grasp_set) == ["wide_cube"]
    warnings = [r for r in caplog.records if "no antipodal grasp" in r.getMessage()]
    assert len(warnings) == 1 and "wide_cube" in warnings[0].getMessage()

    def no_compute(*a, **k):
        raise AssertionError("recomputed a cached verdict")

    monkeypatch.setattr(grasp_sets, "compute_grasp_set", no_compute)
    with pytest.raises(GraspSetError, match="wide_cube"):
        grasp_set_for(cube, fast_grasp_set)
    assert len(grasp_set_for(brick, fast_grasp_set)) > 0
    # a worker that its parent told of the cube stays silent about it
    monkeypatch.setattr(grasp_sets, "_REPORTED_UNGRASPABLE", set())
    grasp_sets.mark_reported(["wide_cube"])
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="envs.grasp_sets"):
        grasp_sets.ungraspable_objects([cube], fast_grasp_set)
    assert not caplog.records
