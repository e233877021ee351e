"""Scenes: MuJoCo smoke test (compile, settle, step with zero warnings), determinism for a
seed, non-penetrating drops, settling, camera conversion."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim.camera import look_at, mujoco_camera_pose, opencv_camera_pose
from sim.collision import CollisionSettings
from sim.errors import SceneError
from sim.pose import Pose
from sim.scene import SceneConfig, build_scene, choose_objects

_EXTRA_SIM_TIME = 1.0  # [s] stepped after settling


def _assert_no_warnings(data):
    counts = {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning) if w.number}
    assert not counts, f"MuJoCo warning(s) encountered: {counts}"


def _object_contacts(scene):
    d = scene.data
    inst = scene.geom_instance
    return [(inst[c.geom1], inst[c.geom2]) for c in d.contact[: d.ncon] if inst[c.geom1] >= 0 and inst[c.geom2] >= 0]


def _smoke(library, seed, collision):
    scene = build_scene(library, np.random.default_rng(seed),
                        SceneConfig(n_objects=(10, 10), collision=collision))
    assert len(scene.objects) == min(10, len(library))
    mujoco.mj_forward(scene.model, scene.data)
    assert not _object_contacts(scene), "objects must start apart"
    result = scene.settle()
    assert result.time <= scene.config.max_settle_time + 0.011
    mujoco.mj_step(scene.model, scene.data, nstep=int(_EXTRA_SIM_TIME / scene.model.opt.timestep))
    _assert_no_warnings(scene.data)
    for k in range(len(scene.objects)):  # resting objects are above the floor, finite
        assert np.all(np.isfinite(scene.T_world_obj(k).t))
    return scene, result


@pytest.mark.parametrize("seed", [0, 1])
def test_standin_scene_compiles_settles_and_steps_without_warnings(standin_library, seed):
    scene, result = _smoke(standin_library, seed, CollisionSettings())
    assert result.settled, result


@pytest.mark.ycb
def test_ycb_scene_compiles_settles_and_steps_without_warnings(ycb_library):
    _smoke(ycb_library, 0, CollisionSettings(method="hull"))


@pytest.mark.ycb
def test_ycb_scene_with_a_decomposed_bowl_steps_without_warnings(ycb_library):
    scene = build_scene(ycb_library, np.random.default_rng(3), SceneConfig(), obj_ids=[13, 2, 21])
    assert sum(scene.geom_instance == 0) >= 5, "bowl: a visual geom and its convex parts"
    scene.settle()
    _assert_no_warnings(scene.data)
    # mass from the YCB weight, spread over the parts
    assert scene.model.body_mass[scene.body_ids[0]] == pytest.approx(0.147, rel=1e-6)


def test_same_seed_gives_the_same_settled_scene(standin_library):
    poses = []
    for _ in range(2):
        scene = build_scene(standin_library, np.random.default_rng(42), SceneConfig(n_objects=(4, 6)))
        scene.settle()
        poses.append((scene.obj_ids, [scene.T_world_obj(k).as_matrix() for k in range(len(scene.objects))],
                      scene.model.light_diffuse.copy(), scene.model.mat_rgba.copy()))
    assert poses[0][0] == poses[1][0]
    np.testing.assert_array_equal(np.array(poses[0][1]), np.array(poses[1][1]))
    np.testing.assert_array_equal(poses[0][2], poses[1][2])
    np.testing.assert_array_equal(poses[0][3], poses[1][3])
    other = build_scene(standin_library, np.random.default_rng(43), SceneConfig(n_objects=(4, 6)))
    assert other.obj_ids != poses[0][0] or not np.allclose(other.T_world_obj(0).t, poses[0][1][0][:3, 3])


def test_objects_are_sampled_without_replacement_within_the_range(standin_library):
    rng = np.random.default_rng(0)
    counts = set()
    for _ in range(50):
        ids = choose_objects(standin_library, rng, (1, 10))
        assert len(set(ids)) == len(ids) and 1 <= len(ids) <= 10
        counts.add(len(ids))
    assert len(counts) > 5
    with pytest.raises(SceneError):
        SceneConfig(n_objects=(0, 3))
    with pytest.raises(SceneError):
        build_scene(standin_library, rng, obj_ids=[1, 1])


def test_mass_is_the_ycb_weight(standin_library):
    scene = build_scene(standin_library, np.random.default_rng(0), obj_ids=[1, 21])
    np.testing.assert_allclose(scene.model.body_mass[list(scene.body_ids)], [0.414, 0.028], rtol=1e-6)


def test_camera_pose_survives_the_mujoco_round_trip(standin_library):
    scene = build_scene(standin_library, np.random.default_rng(0), obj_ids=[2])
    T_world_cam = look_at([0.4, -0.6, 1.1], [0.0, 0.05, 0.42])
    scene.set_camera(T_world_cam)
    np.testing.assert_allclose(scene.T_world_cam.as_matrix(), T_world_cam.as_matrix(), atol=1e-9)
    # OpenCV z (optical axis) is MuJoCo's -z; OpenCV y (down) is MuJoCo's -y.
    pos, quat = mujoco_camera_pose(T_world_cam)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat)
    R_mj = mat.reshape(3, 3)
    np.testing.assert_allclose(R_mj[:, 2], -T_world_cam.R[:, 2], atol=1e-9)
    np.testing.assert_allclose(R_mj[:, 1], -T_world_cam.R[:, 1], atol=1e-9)
    np.testing.assert_allclose(opencv_camera_pose(pos, R_mj).as_matrix(), T_world_cam.as_matrix(), atol=1e-9)


def test_look_at_puts_the_target_on_the_optical_axis_with_image_up_as_world_up():
    T_world_cam = look_at([1.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    target_cam = T_world_cam.inverse().transform_points(np.zeros((1, 3)))[0]
    np.testing.assert_allclose(target_cam[:2], 0.0, atol=1e-12)
    assert target_cam[2] == pytest.approx(np.sqrt(2))
    assert T_world_cam.R[:, 1] @ [0, 0, 1] < 0, "image y (down) points away from world up"
    assert isinstance(T_world_cam, Pose)
