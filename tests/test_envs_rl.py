"""The low-level env as RL libraries want it: with ``camera_size`` (small (H, W, C) uint8
learning images, a flat ``K``) Stable-Baselines3's ``check_env`` passes without a warning, and
PPO's ``MultiInputPolicy`` trains on two vectorised copies with a small network."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import gymnasium as gym

import envs  # noqa: F401

SOUP = 4


def _make(library, fast_world, **kw):
    return gym.make("t6d/YCBGrasp-v0", library=library, target_obj_ids=[SOUP], config=fast_world,
                    camera_size=(128, 128), **kw)


def test_learning_images_are_hwc_uint8_of_the_same_view(standin_library, fast_world):
    from envs.rl_camera import DEPTH_RANGE

    env = _make(standin_library, fast_world)
    obs, _ = env.reset(seed=0)
    assert obs["rgb"].shape == (128, 128, 3) and obs["depth"].shape == (128, 128, 1)
    assert obs["rgb"].dtype == obs["depth"].dtype == np.uint8 and obs["K"].shape == (9,)
    assert env.observation_space.contains(obs)
    # The target's centre projects near the image centre in the small camera, as in the full one.
    w = env.unwrapped.world
    T = w.scene.T_world_cam.inverse() @ w.T_world_target_rest
    K = obs["K"].reshape(3, 3)
    u, v = (K @ T.t)[:2] / T.t[2]
    assert 30 < u < 98 and 30 < v < 98
    d = obs["depth"][int(v), int(u), 0] * DEPTH_RANGE / 255
    assert abs(d - T.t[2]) < 0.1  # the surface in front of the centre, within the object's size
    env.close()


def test_sb3_check_env_passes_without_warnings(standin_library, fast_world):
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    env = _make(standin_library, fast_world)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, warn=True, skip_render_check=True)
    ours = [str(w.message) for w in caught if "stable_baselines3" in (w.filename or "") or "gymnasium" in (w.filename or "")]
    assert not ours, ours
    env.close()
    assert sb3.__version__


@pytest.mark.slow
def test_ppo_runs_256_steps_on_two_vectorised_copies(standin_library, fast_world):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(lambda: _make(standin_library, fast_world, image_obs=True), n_envs=2)
    model = PPO("MultiInputPolicy", venv, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu")
    n_params = sum(p.numel() for p in model.policy.parameters())
    assert n_params < 10_000_000  # 640 x 480 depth flattened gave 109 M
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    venv.close()
