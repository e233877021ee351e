"""The low-level env: Gymnasium's checker, actions move the grasp frame as documented, the
fingers close on command, and the observation without images. The gripper is whichever
``WorldConfig(gripper="auto")`` finds (Menagerie's 2F-85, else the built-in parallel jaw)."""

from __future__ import annotations

import numpy as np
import pytest
import gymnasium as gym
from gymnasium.utils.env_checker import check_env

import envs  # noqa: F401
from sim.pose import Pose

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")
SOUP = 4


def test_check_env_passes(standin_library, fast_world):
    env = gym.make("t6d/YCBGrasp-v0", library=standin_library, target_obj_ids=[SOUP], config=fast_world,
                   render_mode="rgb_array")
    check_env(env.unwrapped)
    frame = env.unwrapped.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    env.close()


def test_translation_actions_move_the_grasp_frame_by_the_scaled_delta(standin_library, fast_world):
    env = gym.make("t6d/YCBGrasp-v0", library=standin_library, target_obj_ids=[SOUP], config=fast_world,
                   image_obs=False)
    obs, _ = env.reset(seed=0)
    assert "rgb" not in obs and env.observation_space.contains(obs)
    p0 = obs["gripper_pose"][:3].copy()
    a = np.zeros(7, np.float32)
    a[0], a[6] = 1.0, -1.0
    for _ in range(10):
        obs, *_ = env.step(a)
    for _ in range(10):  # let the soft weld catch up
        obs, *_ = env.step(np.array([0, 0, 0, 0, 0, 0, -1], np.float32))
    moved = obs["gripper_pose"][:3] - p0
    np.testing.assert_allclose(moved, [10 * env.unwrapped.max_translation, 0, 0], atol=0.01)  # soft weld
    assert obs["gripper_opening"][0] > 0.08  # open
    for _ in range(20):
        obs, *_ = env.step(np.array([0, 0, 0, 0, 0, 0, 1], np.float32))
    assert obs["gripper_opening"][0] < 0.01  # closed on nothing
    assert not obs["contacts"].any()
    env.close()


def test_same_seed_same_trajectory(standin_library, fast_world):
    env = gym.make("t6d/YCBGrasp-v0", library=standin_library, target_obj_ids=[SOUP], config=fast_world,
                   image_obs=False)
    poses = []
    for _ in range(2):
        env.reset(seed=4)
        rng = np.random.default_rng(0)
        for _ in range(5):
            obs, *_ = env.step(rng.uniform(-1, 1, 7).astype(np.float32))
        poses.append(obs["gripper_pose"])
    np.testing.assert_array_equal(poses[0], poses[1])
    env.close()


def test_a_scripted_low_level_grasp_earns_the_reward(standin_library, fast_world):
    from scipy.spatial.transform import Rotation

    env = gym.make("t6d/YCBGrasp-v0", library=standin_library, target_obj_ids=[SOUP], config=fast_world,
                   image_obs=False)
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    idx, R, t, _ = u.world.planner.plan(u.world.T_world_target_rest, u.world.target_k)  # the ground-truth pose
    a_dir = R[0][:, 2]
    waypoints = [(t[0] - 0.1 * a_dir, -1, 25), (t[0], -1, 20), (t[0], 1, 20),
                 (t[0] + np.array([0, 0, 0.15]), 1, 40)]
    rewards = []
    # The controller integrates its own command from the reset's observed grasp frame, by the
    # documented action semantics (t += a[:3] * max_translation, R = exp(a[3:6] * max_rotation) R):
    # the env's private command is not read.
    qw, qx, qy, qz = obs["gripper_pose"][3:]
    T = Pose(Rotation.from_quat([qx, qy, qz, qw]).as_matrix(), obs["gripper_pose"][:3])
    for target, grip, n in waypoints:
        for _ in range(n):
            a = np.zeros(7, np.float32)
            a[:3] = np.clip((target - T.t) / u.max_translation, -1, 1)
            a[3:6] = np.clip(Rotation.from_matrix(R[0] @ T.R.T).as_rotvec() / u.max_rotation, -1, 1)
            a[6] = grip
            obs, r, terminated, truncated, info = env.step(a)
            a64 = np.clip(a.astype(np.float64), -1.0, 1.0)
            T = Pose(Rotation.from_rotvec(a64[3:6] * u.max_rotation).as_matrix() @ T.R, T.t + a64[:3] * u.max_translation)
            rewards.append(r)
            if terminated:
                break
        if terminated:
            break
    assert terminated and rewards[-1] == 1.0 and info["is_success"]
    env.close()


@pytest.mark.parametrize("action, words", [
    (np.full(7, np.nan, np.float32), "finite"),
    (np.array([0, 0, np.inf, 0, 0, 0, 0], np.float32), "finite"),
    (np.zeros(6, np.float32), "Expected (7,)"),
    (np.zeros((1, 7), np.float32), "Expected (7,)"),
    (np.array(["a"] * 7), "dtype"),
])
def test_a_non_finite_or_malformed_action_raises_a_value_error(standin_library, action, words, fast_world):
    env = gym.make("t6d/YCBGrasp-v0", library=standin_library, target_obj_ids=[SOUP], config=fast_world,
                   image_obs=False)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=__import__("re").escape(words)):
        env.step(action)
    env.close()


def test_a_mujoco_instability_warning_ends_the_episode_as_unstable(standin_library, fast_world):
    """MuJoCo resets a diverged state itself (time 0, finite again): the env must not go on."""
    env = gym.make("t6d/YCBGrasp-v0", library=standin_library, target_obj_ids=[SOUP], config=fast_world,
                   image_obs=False)
    env.reset(seed=0)
    env.step(np.zeros(7, np.float32))
    d = env.unwrapped.world.scene.data
    d.qvel[:] = 1e12  # beyond MuJoCo's mjMAXVAL: it warns (BADQVEL) and resets
    obs, reward, terminated, truncated, info = env.step(np.zeros(7, np.float32))
    assert terminated and not truncated and reward == 0.0 and info["outcome"] == "unstable"
    assert env.observation_space.contains(obs) and np.all(np.isfinite(obs["gripper_pose"]))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(7, np.float32))
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.zeros(7, np.float32))
    assert not terminated and info["outcome"] == "running"
    env.close()
