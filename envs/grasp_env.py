"""``t6d/YCBGrasp-v0``: low-level end-effector control of the floating 2F-85 over a YCB scene."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from envs.errors import ActionError, EnvConfigError
from envs.grasp_execution import clear_instability_warnings, instability_warned
from envs.outcome import RUNNING, SUCCESS_INFO_KEY, Outcome
from envs.rl_camera import depth_to_uint8
from envs.task_env import image_spaces
from envs.world import GraspWorld, choose_target
from envs.world_config import WorldConfig
from sim.camera import YCBV_INTRINSICS, mat_to_quat_wxyz
from sim.pose import Pose


class YCBGraspEnv(gym.Env[dict, np.ndarray]):
    """
    ## Description
    A Robotiq 2F-85 (MuJoCo Menagerie) on a free-floating 6-DoF base -- its own free body welded
    to a mocap body -- above a table with a YCB-Video target (and optional distractors), the
    same seeded, settled scenes as ``t6d/YCBGraspTask-v2``. Each step moves the commanded grasp
    frame (origin between the pads, x = closing axis, z = approach axis) by a bounded delta and
    sets the finger command; physics runs ``control_dt / timestep`` substeps.

    ## Action Space
    ``Box(-1, 1, (7,), float32)``, scaled:

    | Num | Action                                   | Min | Max | Unit |
    |-----|------------------------------------------|-----|-----|------|
    | 0-2 | grasp-frame translation, world x, y, z   | -1  | 1   | position (m), x ``max_translation`` |
    | 3-5 | rotation vector (axis-angle), world axes | -1  | 1   | angle (rad), x ``max_rotation`` |
    | 6   | fingers: -1 open .. 1 closed             | -1  | 1   | - (actuator ctrl 0..255) |

    ## Observation Space
    | Key               | Shape         | Dtype   | Meaning                                  | Unit |
    |-------------------|---------------|---------|------------------------------------------|------|
    | `rgb`             | (480, 640, 3) | uint8   | scene camera (only with ``image_obs``)   | -    |
    | `depth`           | (480, 640)    | float32 | z along the optical axis (``image_obs``) | depth (m) |
    | `K`               | (3, 3)        | float64 | pinhole intrinsics                       | pixels (px) |
    | `mask`            | (480, 640)    | int16   | instance index, -1 none (``include_mask``) | - |
    | `gripper_pose`    | (7,)          | float64 | grasp frame in the world: x, y, z, qw, qx, qy, qz | position (m), - |
    | `gripper_opening` | (1,)          | float64 | distance between the pads                | position (m) |
    | `contacts`        | (2,)          | int8    | left / right pad touches an object       | -    |

    With ``camera_size=(h, w)`` (learning images, e.g. (128, 128), for RL libraries; the
    estimator's 640 x 480 camera is unchanged elsewhere): ``rgb`` (h, w, 3) uint8 and ``depth``
    (h, w, 1) uint8 (0 = no surface, k = k x 2.0 / 255 m, ``envs.rl_camera``) of the same
    viewpoint and vertical field of view, ``K`` (9,) float64 (row-major, that image's
    intrinsics); no ``mask``. Stable-Baselines3's ``check_env`` passes it without warnings.

    ## Rewards
    ``reward = reward_success``: 1 on the step the target's centre of mass is >= 0.10 m above its
    resting height while a pad touches it, else 0.

    ## Starting State
    As in ``t6d/YCBGraspTask-v2`` (stable-pose target, settled, camera on the target); the
    gripper starts open, pointing down, ``start_height`` above the target's centre.

    ## Episode End
    Terminates on success or when physics diverges (``info["outcome"] == "unstable"``: NaN or
    exploding velocities, or any MuJoCo divergence warning in ``data.warning``, after which
    MuJoCo has reset the state); ``info["outcome"]`` is ``"running"`` otherwise. A step after
    an unstable end raises ``RuntimeError`` (call ``reset``); a non-finite, wrongly shaped or non-numeric
    action raises ``ValueError`` (``envs.errors.ActionError``);
    truncated by the ``TimeLimit`` of the registration (300 steps = 15 s).

    ## Arguments
    ``library``, ``target_obj_ids``, ``config`` (``envs.world_config.WorldConfig``), ``control_dt`` [s],
    ``max_translation`` [m/step], ``max_rotation`` [rad/step], ``image_obs`` (render the scene
    camera every step), ``include_mask``, ``start_height`` [m], ``camera_size`` ((height, width)
    [px] of the learning images, None = the estimator's camera), ``render_mode`` (``"rgb_array"``:
    the free viewer camera).

    ## Version History
    - v0: the current version; what it went through is in ``CHANGELOG.md``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, library=None, target_obj_ids=None, config: WorldConfig | None = None,
                 control_dt: float = 0.05, max_translation: float = 0.02, max_rotation: float = 0.1,
                 image_obs: bool = True, include_mask: bool = False, start_height: float = 0.25,
                 camera_size: tuple[int, int] | None = None, render_mode: str | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise EnvConfigError(f"render_mode must be 'rgb_array' or None, found {render_mode!r}")
        self.render_mode = render_mode
        self.world = GraspWorld(library, config)
        ids = list(target_obj_ids) if target_obj_ids is not None else self.world.library.obj_ids
        if not ids or any(i not in self.world.library for i in ids):
            raise EnvConfigError(f"target_obj_ids {ids} not all in the library {self.world.library.obj_ids}")
        self.target_obj_ids = [int(i) for i in ids]
        timestep = self.world.config.scene.timestep
        self.n_substeps = max(1, int(round(control_dt / timestep)))
        self.control_dt = self.n_substeps * timestep
        self.max_translation, self.max_rotation = float(max_translation), float(max_rotation)
        self.image_obs, self.include_mask = image_obs, include_mask
        self.start_height = float(start_height)
        self.camera_size = None if camera_size is None else (int(camera_size[0]), int(camera_size[1]))
        if self.camera_size is not None:
            if min(self.camera_size) < 1 or len(camera_size) != 2:
                raise EnvConfigError(f"camera_size must be (height, width) > 0, found {camera_size!r}")
            if include_mask:
                raise EnvConfigError("include_mask is not available with camera_size (the learning images)")
            h, w = self.camera_size
            obs = {"rgb": spaces.Box(0, 255, (h, w, 3), np.uint8),
                   "depth": spaces.Box(0, 255, (h, w, 1), np.uint8)} if image_obs else {}
            obs["K"] = spaces.Box(0.0, np.inf, (9,), np.float64)
        else:
            intr = YCBV_INTRINSICS
            obs = image_spaces(intr.height, intr.width, include_mask) if image_obs else {}
            if not image_obs:
                obs["K"] = spaces.Box(0.0, np.inf, (3, 3), np.float64)
        obs.update(
            gripper_pose=spaces.Box(-np.inf, np.inf, (7,), np.float64),
            gripper_opening=spaces.Box(0.0, self.world.gripper.model.max_opening, (1,), np.float64),
            contacts=spaces.MultiBinary(2),
        )
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (7,), np.float32)
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.control_dt))}
        self._T_cmd: Pose | None = None
        self._done = True
        self._camera = None  # envs.rl_camera.SmallCamera of the scene, with camera_size

    def _obs(self) -> dict:
        w = self.world
        if self._camera is not None:
            out: dict[str, Any] = {"K": self._camera.intrinsics.K.ravel()}
            if self.image_obs:
                out["rgb"] = w.noisy_rgb(self._camera.render_rgb())
                out["depth"] = depth_to_uint8(w.noisy_depth(self._camera.render_depth()))
        else:
            out = {"K": w.scene.intrinsics.K.astype(np.float64)}
        if self.image_obs and self._camera is None:
            out["rgb"] = w.noisy_rgb(w.renderer.render_rgb())
            out["depth"] = w.noisy_depth(w.renderer.render_depth()).astype(np.float32)
            if self.include_mask:
                out["mask"] = w.renderer.render_instances().astype(np.int16)
        T = w.handles.T_world_grasp(w.scene.data)
        out["gripper_pose"] = np.concatenate([T.t, mat_to_quat_wxyz(T.R)])
        out["gripper_opening"] = np.array([np.clip(w.handles.opening(w.scene.data), 0.0, w.handles.max_opening)])
        out["contacts"] = np.array(w.handles.pad_contacts(w.scene.model, w.scene.data,
                                                          lambda g: w.scene.geom_instance[g] >= 0), dtype=np.int8)
        return out

    def _target_height(self) -> float:
        w = self.world  # centre-of-mass height above its rest value, as the task env's outcome
        return float(w.scene.data.xipos[w.scene.body_ids[w.target_k]][2] - self._rest_com_z)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._close_camera()
        w = self.world
        if w.clutter:  # a pile of target_obj_ids, its target drawn by the pile's target rule (envs.pile)
            w.build_pile(np.random.default_rng(int(self.np_random.integers(2**63 - 1))), self.target_obj_ids)
            target = w.scene.objects[w.target_k].obj_id
        else:
            target, scene_rng = choose_target(self.np_random, self.target_obj_ids, options)
            w.build(scene_rng, target)
        if self.camera_size is not None:
            from envs.rl_camera import SmallCamera

            self._camera = SmallCamera(w.scene, *self.camera_size)
        start = Pose(np.diag([1.0, -1.0, -1.0]), w.T_world_target_rest.t + np.array([0.0, 0.0, self.start_height]))
        w.handles.teleport(w.scene.model, w.scene.data, start)
        w.scene.data.ctrl[w.handles.actuator] = w.handles.ctrl_open
        self._T_cmd = start
        self._done = False
        self._rest_com_z = float(w.scene.data.xipos[w.scene.body_ids[w.target_k]][2])
        return self._obs(), {"target_obj_id": int(target), "target_name": w.scene.objects[w.target_k].name,
                             **w.placement_info}

    def step(self, action):
        import mujoco
        from scipy.spatial.transform import Rotation

        if self._done:
            raise RuntimeError("step() called before reset() or after the episode ended as unstable; call reset() first")
        a = np.asarray(action)
        if a.dtype.kind not in "biuf":
            raise ActionError(f"the action must be a real number array of shape (7,), found dtype {a.dtype}")
        if a.shape != (7,):
            raise ActionError(f"Action dimension mismatch. Expected (7,), found {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ActionError(f"the action must be finite, found {a.tolist()} (NaN/inf at "
                              f"{np.flatnonzero(~np.isfinite(a)).tolist()})")
        a = np.clip(a.astype(np.float64), -1.0, 1.0)
        w = self.world
        m, d = w.scene.model, w.scene.data
        dR = Rotation.from_rotvec(a[3:6] * self.max_rotation).as_matrix()
        self._T_cmd = Pose(dR @ self._T_cmd.R, self._T_cmd.t + a[:3] * self.max_translation)
        w.handles.set_target(d, self._T_cmd)
        h = w.handles
        d.ctrl[h.actuator] = h.ctrl_open + (h.ctrl_closed - h.ctrl_open) * (a[6] + 1.0) / 2.0
        clear_instability_warnings(d)
        mujoco.mj_step(m, d, nstep=self.n_substeps)
        # A MuJoCo divergence warning means it has reset the state itself (time 0, the
        # gripper back at its initial pose): finite, but not this episode's state any more.
        ok = bool(not instability_warned(d) and np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
                  and np.abs(d.qvel).max(initial=0.0) <= w.config.execution.max_speed)
        info: dict[str, Any] = {"target_obj_id": int(w.scene.objects[w.target_k].obj_id)}
        if not ok:
            mujoco.mj_resetData(m, d)  # keep the observation finite; the episode is over
            mujoco.mj_forward(m, d)
            self._done = True
            info.update({"outcome": Outcome.UNSTABLE.value, "target_height": float("nan"), "reward_success": 0.0,
                         SUCCESS_INFO_KEY: False})
            return self._obs(), 0.0, True, False, info
        obs = self._obs()
        height = self._target_height()
        touching = bool(obs["contacts"].any()) and self._touches_target()
        success = height >= w.config.execution.success_height and touching
        reward = 1.0 if success else 0.0
        info.update({"outcome": Outcome.SUCCESS.value if success else RUNNING, "target_height": height,
                     "reward_success": reward, SUCCESS_INFO_KEY: success})
        return obs, reward, success, False, info

    def _touches_target(self) -> bool:
        w = self.world
        k = w.target_k
        left, right = w.handles.pad_contacts(w.scene.model, w.scene.data, lambda g: w.scene.geom_instance[g] == k)
        return left or right

    def render(self):
        if self.render_mode is None or self.world.scene is None:
            return None
        return self.world.render_viewer()

    def _close_camera(self) -> None:
        if self._camera is not None:
            self._camera.close()
            self._camera = None

    def close(self) -> None:
        self._close_camera()
        self.world.close()
