"""The Panda: attaches to a sim/ scene, differential IK reaches reachable poses inside the
joint limits, and the position servos track the IK solution under physics."""

from __future__ import annotations

import numpy as np
import pytest

from sim.pose import Pose
from sim.scene import SceneConfig


@pytest.fixture(scope="module")
def panda_scene(menagerie, standin_library):
    from envs.robot_scene import build_panda_scene

    cfg = SceneConfig()
    return build_panda_scene(standin_library, np.random.default_rng(0), cfg, [4],
                             [Pose(np.eye(3), [0.0, 0.0, cfg.table_top_z + 0.06])])


def _down(x, y, z):
    return Pose(np.diag([1.0, -1.0, -1.0]), [x, y, z])  # tool z (approach) pointing down


@pytest.mark.parametrize("target", [(0.0, 0.0, 0.55), (0.1, -0.15, 0.5), (-0.1, 0.2, 0.65)])
def test_ik_reaches_reachable_poses_within_the_joint_limits(panda_scene, target):
    scene, ik = panda_scene
    q, ok = ik.solve(scene.data, _down(*target))
    assert ok
    assert np.all(q >= ik.lo - 1e-12) and np.all(q <= ik.hi + 1e-12)


def test_ik_clips_to_the_limits_for_an_unreachable_pose(panda_scene):
    scene, ik = panda_scene
    q, ok = ik.solve(scene.data, _down(2.0, 0.0, 0.5))  # 2.5 m from the base: out of reach
    assert not ok
    assert np.all(q >= ik.lo) and np.all(q <= ik.hi)


def test_servos_track_the_ik_solution(panda_scene):
    import mujoco

    scene, ik = panda_scene
    T = _down(0.05, 0.1, 0.6)
    q, ok = ik.solve(scene.data, T)
    assert ok
    ik.command(scene.data, q)
    mujoco.mj_step(scene.model, scene.data, nstep=1500)  # 3 s
    err = ik.error(scene.data, T)
    assert np.linalg.norm(err[:3]) < 0.01 and np.linalg.norm(err[3:]) < np.deg2rad(3)


# -- the Panda carrying the 2F-85 in the envs ------------------------------------------------
def _panda_config(fast_world, gripper: str = "auto"):
    import dataclasses

    return dataclasses.replace(fast_world, robot="panda", gripper=gripper)


@pytest.mark.parametrize("obj_id,seed", [(4, 0), (21, 1)])
def test_panda_task_env_lifts_with_the_oracle(panda_scene, standin_library, obj_id, seed, fast_world):
    import gymnasium as gym

    import envs  # noqa: F401

    env = gym.make("t6d/YCBGraspTask-v2", library=standin_library, target_obj_ids=[obj_id], config=_panda_config(fast_world))
    env.reset(seed=seed)
    world = env.unwrapped.world
    arm_q = world.scene.data.qpos[world.handles.ik.qadr].copy()
    _, reward, terminated, _, info = env.step(0)
    assert terminated and info["outcome"] == "success" and reward == 1.0, info["detail"]
    # The grasp went through the arm: it moved inside its limits, no free-floating base exists.
    q = world.scene.data.qpos[world.handles.ik.qadr]
    assert np.abs(q - arm_q).max() > 0.1
    assert np.all(q >= world.handles.ik.lo - 1e-6) and np.all(q <= world.handles.ik.hi + 1e-6)
    assert world.handles.mocap_id == -1 and world.handles.base_qpos == -1
    env.close()


def test_panda_low_level_env_passes_the_checker_and_follows_actions(panda_scene, standin_library, fast_world):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import envs  # noqa: F401

    env = gym.make("t6d/YCBGrasp-v0", library=standin_library, target_obj_ids=[4], config=_panda_config(fast_world),
                   image_obs=False)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    p0 = obs["gripper_pose"][:3].copy()
    a = np.zeros(7, np.float32)
    a[2], a[6] = 1.0, -1.0  # up, open
    for _ in range(10):
        obs, *_ = env.step(a)
    for _ in range(15):
        obs, *_ = env.step(np.array([0, 0, 0, 0, 0, 0, -1], np.float32))
    np.testing.assert_allclose(obs["gripper_pose"][:3] - p0, [0, 0, 10 * env.unwrapped.max_translation], atol=0.01)
    env.close()


def test_panda_carries_the_builtin_gripper_through_the_same_handles(panda_scene, standin_library, fast_world):
    import gymnasium as gym

    import envs  # noqa: F401

    env = gym.make("t6d/YCBGraspTask-v2", library=standin_library, target_obj_ids=[4],
                   config=_panda_config(fast_world, "builtin"))
    env.reset(seed=0)
    assert env.unwrapped.world.gripper.label == "builtin_parallel_jaw"
    _, reward, terminated, _, info = env.step(0)
    assert terminated and info["outcome"] == "success" and reward == 1.0, info["detail"]
    env.close()


def test_the_panda_senses_the_table_through_its_joint_torques_when_placing(panda_scene, standin_library, fast_world,
                                                                           monkeypatch):
    """A place on the Panda stops on its own force estimate ("force"), not at the commanded
    height's stop: its stiff servos let the hand lag ~1 mm per 0.2 s while pushing the object into
    the table, which the floating mount's lag signal misses; the joint-torque estimate of the upward
    force at the hand stays within a few N in free air and grows by tens of N on contact."""
    import dataclasses

    import gymnasium as gym

    import envs  # noqa: F401
    from envs.place_execution import PlaceExecutor
    from envs.place_goal import PlaceConfig
    from envs.world_config import TaskConfig

    seen = []
    descend = PlaceExecutor._descend
    monkeypatch.setattr(PlaceExecutor, "_descend", lambda self, *a: seen.append(self) or descend(self, *a))
    config = dataclasses.replace(_panda_config(fast_world), task=TaskConfig(place=PlaceConfig()))
    env = gym.make("t6d/YCBGraspTask-v2", library=standin_library, target_obj_ids=[9], config=config)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(0)
    assert terminated and info["outcome"] == "placed", info["detail"]
    attempt = env.unwrapped.last_attempt
    assert attempt.place.contact == "force"
    sensed = np.asarray(seen[0].descent_signal)
    window = int(round(PlaceConfig().contact_window / env.unwrapped.world.config.execution.control_dt))
    rises = sensed[window:] - sensed[:-window]
    assert rises[:-1].max() < PlaceConfig().contact_force < rises[-1]  # quiet until the step it fired
    env.close()
