"""``t6d/YCBGraspTask-v2``: one pose-driven grasp attempt per episode, for benchmarking."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from envs.attempt_result import AttemptResult
from envs.closed_loop import LoopConfig
from envs.errors import ActionError, EnvConfigError
from envs.outcome import SUCCESS_INFO_KEY
from envs.pile import PileState
from envs.robots.wrist_camera import wrist_mount
from envs.world import GraspWorld, choose_target, pile_generator
from envs.world_config import WorldConfig
from sim.camera import YCBV_INTRINSICS
from sim.pose import Pose
from t6d.detection import Detection, select_target_detection
from t6d.estimators import Estimator, FrameContext, make_estimator

ATTEMPT = 0  # the only action when the env holds its own estimator


def image_spaces(height: int, width: int, include_mask: bool) -> dict[str, spaces.Space]:
    out: dict[str, spaces.Space] = {
        "rgb": spaces.Box(0, 255, (height, width, 3), np.uint8),
        "depth": spaces.Box(0.0, np.inf, (height, width), np.float32),
        "K": spaces.Box(0.0, np.inf, (3, 3), np.float64),
    }
    if include_mask:
        out["mask"] = spaces.Box(-1, np.iinfo(np.int16).max, (height, width), np.int16)
    return out


class YCBGraspTaskEnv(gym.Env[dict, Any]):
    """
    ## Description
    One scripted grasp of a YCB-Video object on a table, driven by an estimated 6D pose. ``reset``
    builds a seeded, settled MuJoCo scene (the target in a stable resting pose that admits a
    Robotiq 2F-85 grasp, optional distractors), aims the camera at it and returns the image.
    ``step`` takes the estimate (or asks the estimator given at construction), plans a grasp from
    the object's mesh-derived grasp set transformed by the *estimated* pose, and runs pre-grasp ->
    approach -> close -> lift 0.15 m -> hold 2 s with a free-floating 2F-85 (MuJoCo Menagerie), or
    with the Franka Panda carrying it (``config=WorldConfig(robot="panda")``, differential IK).
    Ground truth is used only to score. The episode always ends after that one step.

    ## Action Space
    With an estimator given at construction: ``Discrete(1)`` (the action only triggers the attempt).
    Without: a ``Dict`` holding the estimate of the *target's* pose (observation ``target_obj_id``):

    | Key         | Shape  | Range   | Meaning                                      | Unit |
    |-------------|--------|---------|----------------------------------------------|------|
    | `detected`  | ()     | {0, 1}  | 0 = no pose found for the target             | -    |
    | `R_cam_obj` | (3, 3) | [-1, 1] | rotation, object in camera (projected to SO(3)) | -  |
    | `t_cam_obj` | (3,)   | [-3, 3] | translation, object in camera (OpenCV axes)  | position (m) |

    A malformed action (not a dict, a key missing or unknown, another shape, a non-numeric
    dtype, ``detected`` not 0/1) raises a ``ValueError`` naming the key. A pose that is
    non-finite or not within ``t6d.detection.ROTATION_TOLERANCE`` of a rotation is an invalid
    estimate: the episode ends with ``info["outcome"] == "invalid_estimate"``, nothing executed.

    ## Observation Space
    | Key             | Shape        | Dtype   | Meaning                                   | Unit |
    |-----------------|--------------|---------|-------------------------------------------|------|
    | `rgb`           | (480, 640, 3)| uint8   | scene camera image                        | -    |
    | `depth`         | (480, 640)   | float32 | z along the optical axis, 0 = no surface  | depth (m) |
    | `K`             | (3, 3)       | float64 | pinhole intrinsics (OpenCV)               | pixels (px) |
    | `mask`          | (480, 640)   | int16   | instance index per pixel, -1 = none (only with `include_mask=True`) | - |
    | `target_obj_id` | ()           | int64   | BOP id of the object to grasp (Discrete)  | -    |

    After the step the observation is a fresh render of the scene (object lifted or not).

    What is rendered is what is read: the estimator's needs (``Estimator.reads_images``), the
    planner's (a pile's collision scene reads the depth image of an estimate), and the caller's
    (``observe_images``). With ``observe_images=False`` (the benchmark's env: it reads only
    ``info`` and the reward) an estimator that does not read images (the oracles) gets blank
    ``rgb`` and ``depth`` of the right shapes (no depth noise drawn either; that generator feeds
    nothing else), and ``step`` returns the reset's observation again instead of a fresh render.
    The mask (``include_mask``) is always the real one. The attempt, ``info`` and the reward are
    the same either way (``tests/test_episode_speed.py``).

    ## Rewards
    ``reward = reward_success``: 1 if the outcome is ``success`` (target >= 0.10 m above its
    resting height at the end of the hold, in the gripper), else 0.

    ## Starting State
    The target is placed in one of its stable poses (trimesh, on the convex hull) chosen with
    its probability among those admitting >= 5 feasible grasps, uniform yaw, +-2 cm x-y; the
    scene settles (velocity criterion of ``sim.scene``); the camera looks at the target from
    0.75-1.1 m, 30-75 deg elevation; the gripper is parked 0.8 m above the table.

    With ``config=WorldConfig(scene_kind="clutter")`` the scene is a pile instead
    (``envs.pile``): 4-8 objects of ``target_obj_ids`` (the pool; ``options["pool"]`` overrides
    it) dropped and settled, the camera aimed at the pile, the target drawn among the objects at
    least 30 % visible that admit a collision-free grasp (``options["target_obj_id"]`` is refused;
    ``options["pile_state"]`` rebuilds a pile a clearing run left). The grasp is planned among the
    neighbours (``envs.obstacles``: for the oracle in the true scene, for any other estimator
    from the depth image and its detections); the reset's info and the step's carry the pile's
    fields (``n_objects``, ``target_visib_fract``, ``n_touching``, ``redraws``) and the step's the
    neighbours' (``neighbour_max_push`` [m], ``neighbours_off_table``, ``collision_with``).

    ## Episode End
    Terminates after the single step. ``info["outcome"]`` is one of ``success``, ``missed``,
    ``wrong_object``, ``slipped``, ``collision``, ``no_detection``, ``invalid_estimate`` (the
    pose was non-finite or not a rotation: nothing executed, errors None), ``unstable`` (physics
    diverged -- the attempt ends there, no exception). ``info`` also carries the pose used
    (``T_cam_obj_used``, 4x4, None without a detection), the ground truth (``T_cam_obj_gt``),
    the pose errors (``errors``: ``add``, ``adds`` [m], ``rotation_error_deg`` [deg],
    ``translation_error`` [m]), the grasp executed (``T_world_grasp``, ``grasp_width`` [m]),
    ``detail``, ``sim_time`` [s], ``target_final_height`` [m], ``reward_success`` and
    ``is_success`` (``envs.outcome.SUCCESS_INFO_KEY``, the key ``t6d/YCBGrasp-v0`` uses too). The same
    facts typed are ``env.unwrapped.last_attempt`` (``envs.attempt_result.AttemptResult``, None until a
    step; what the benchmark's record is mapped from), kept out of ``info`` so that it stays plain data.

    ## Arguments
    - ``library``: ``ObjectLibrary``, a models folder path, or None (``$T6D_MODELS_DIR`` or stand-ins).
    - ``estimator``: an ``Estimator``, ``"oracle"``, ``"noisy"``, ``"t6d"`` or None (pose via action).
    - ``estimator_kwargs``: passed to ``make_estimator`` for a name.
    - ``target_obj_ids``: targets drawn (uniformly, seeded) per episode; default all.
    - ``config``: ``envs.world_config.WorldConfig`` (scene kind, distractors, planner, execution).
    - ``include_mask``: add the instance mask to the observation.
    - ``loop``: ``envs.closed_loop.LoopConfig`` (None: the open loop). ``closed``: during the
      reach a frame of ``loop.camera`` (the scene camera, or the D405 on the wrist,
      ``envs.robots.wrist_camera``) every ``1 / loop.replan_hz`` s of sim time is estimated, the
      estimate applied ``loop.latency`` s after its frame, and the grasp re-planned when the target
      moved more than ``loop.replan_threshold`` (m) or ``loop.replan_threshold_deg``
      (``envs.closed_loop``). Before every ``estimate`` the estimator learns the frame's camera
      pose, time and loop (``Estimator.set_frame_context``). The step's info adds
      ``n_estimates``, ``n_replans``, ``grasp_switches``, ``time_to_grasp`` [s] and ``last_errors``.
      ``config.motion`` moves the target from the first image on (``envs.motion``).
    - ``render_mode``: ``"rgb_array"`` (viewer camera now) or ``"rgb_array_list"`` (viewer frames
      of the whole attempt at ``metadata["render_fps"]``; ``envs.video.record_episodes`` writes them
      as one MP4 per episode).

    - ``observe_images``: the observation carries the camera's RGB and depth (default); False
      renders them only where the estimator or the planner reads them (see above).
    - ``full_masks``: every frame carries each object's unoccluded silhouette too (BOP's ``mask/``
      and ``px_count_all``: what ``t6d bench export`` writes); 2-5x slower to render, and nothing
      in an attempt reads it.

    ## Version History
    - v2: a pile's estimated episodes plan among the scene a robot would build (``--obstacles carved``:
      the depth points and the detected models where the image does not show free space, one detection
      per object), not the estimated poses alone; a refused or colliding pile grasp says in ``info``
      whether the scene model caused it (``scene_model_failure``); the collision scene's models are their
      surfaces 4 mm apart. ``+depth`` restarts a bad fit, and a place on the Panda senses the table through
      its joint torques; single scenes are otherwise v1's (``CHANGELOG.md``).
      ``t6d/YCBGraspTask-v1`` and ``-v0`` remain as deprecated aliases.
    - v1: what is rendered follows what is read (``observe_images``, ``full_masks``,
      ``Estimator.reads_images``), replacing ``WorldConfig.lean``; frames carry visible masks
      only unless ``full_masks``. Attempts, ``info`` and rewards are those of v0.
    - v0: the first version; the changes it went through are in ``CHANGELOG.md``. ``t6d/YCBGraspTask-v0``
      remains as a deprecated alias of v1.
        """

    metadata = {"render_modes": ["rgb_array", "rgb_array_list"], "render_fps": 25}

    def __init__(self, library=None, estimator: Estimator | str | None = "oracle",
                 estimator_kwargs: dict | None = None, target_obj_ids=None, config: WorldConfig | None = None,
                 include_mask: bool = False, loop: LoopConfig | None = None, render_mode: str | None = None,
                 observe_images: bool = True, full_masks: bool = False) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise EnvConfigError(f"render_mode must be one of {self.metadata['render_modes']} or None, "
                                 f"found {render_mode!r}")
        self.render_mode = render_mode
        self.world = GraspWorld(library, config)
        ids = list(target_obj_ids) if target_obj_ids is not None else self.world.library.obj_ids
        unknown = [i for i in ids if i not in self.world.library]
        if unknown or not ids:
            raise EnvConfigError(f"target_obj_ids {unknown or ids} not in the library; "
                                 f"available: {self.world.library.obj_ids}")
        self.target_obj_ids = [int(i) for i in ids]
        self.estimator = make_estimator(estimator, **(estimator_kwargs or {}))
        self.include_mask = include_mask
        self.observe_images = bool(observe_images)
        self.full_masks = bool(full_masks)
        self.loop = loop or LoopConfig()
        self.last_attempt: AttemptResult | None = None  # the last step's attempt, typed (see the class docstring)
        intr = YCBV_INTRINSICS
        obs = image_spaces(intr.height, intr.width, include_mask)
        obs["target_obj_id"] = spaces.Discrete(max(self.world.library.obj_ids) + 1)
        self.observation_space = spaces.Dict(obs)
        if self.estimator is not None:
            self.action_space = spaces.Discrete(1)
        else:
            self.action_space = spaces.Dict({
                "detected": spaces.Discrete(2),
                "R_cam_obj": spaces.Box(-1.0, 1.0, (3, 3), np.float64),
                "t_cam_obj": spaces.Box(-3.0, 3.0, (3,), np.float64),
            })
        self._frame = None
        self._frames: list[np.ndarray] = []
        self._done = True
        # An episode recorder (``benchmark.recording.EpisodeRecorder``: scene, estimate, step, attempt) or
        # None; it reads what the episode computes and changes nothing of it.
        self.recorder = None

    @property
    def frame(self):
        """The ``sim.render.Frame`` of the last ``reset``: what the estimator receives first (its
        images blank where nothing reads them, see ``observe_images``), with its ground truth."""
        return self._frame

    @property
    def loop(self) -> LoopConfig:
        """How the attempt uses its estimator (``envs.closed_loop.LoopConfig``); settable between
        episodes (the benchmark's worker does). A wrist camera on a gripper without a mount for it
        is refused here, in one line."""
        return self._loop

    @loop.setter
    def loop(self, loop: LoopConfig) -> None:
        if loop.camera == "wrist":
            wrist_mount(self.world.gripper.hand)
        self._loop = loop

    # -- helpers ------------------------------------------------------------------------
    def _observe(self, frame=None) -> dict:
        w = self.world
        if frame is not None:
            rgb, depth, inst = frame.rgb, frame.depth, frame.instance
        else:
            rgb, depth = w.noisy_rgb(w.renderer.render_rgb()), w.noisy_depth(w.renderer.render_depth())
            inst = w.renderer.render_instances() if self.include_mask else None
        obs = {"rgb": np.ascontiguousarray(rgb, dtype=np.uint8), "depth": np.asarray(depth, dtype=np.float32),
               "K": w.scene.intrinsics.K.astype(np.float64)}
        if self.include_mask:
            obs["mask"] = np.asarray(inst, dtype=np.int16)
        obs["target_obj_id"] = np.int64(w.scene.objects[w.target_k].obj_id)
        return obs

    def estimate_frame(self, frame) -> list[Detection]:
        """The estimator's detections in ``frame`` (a ``sim.render.Frame`` of this episode), given
        first what every estimate of an episode is given: the frame's ground truth and, for a
        ground-truth estimator, the grasp planned from the target's true pose. The caller has set
        the frame's context (``Estimator.set_frame_context``)."""
        gt = self.world.ground_truth(frame)
        self.estimator.set_ground_truth(gt)
        if self.estimator.uses_ground_truth:  # the grasp planned from the true pose (structured noise's axes)
            ref = self.world.reference_grasp()
            self.estimator.set_reference_grasp(self.world.scene.objects[self.world.target_k].obj_id,
                                               None if ref is None else ref.T_obj_grasp)
        return self.estimator.estimate(frame.rgb, frame.depth, frame.K)

    def _grab(self) -> None:
        if self.render_mode == "rgb_array_list":
            self._frames.append(self.world.render_viewer())

    def _observe_loop(self, t0: float) -> Pose | None:
        """A closed loop's frame: render the loop's camera now, estimate, and return the target's
        world pose (None: out of view or not detected; the loop keeps its last estimate).
        ``t0``: the sim time of the first image [s]."""
        import time

        w = self.world
        start = time.perf_counter()
        images = reads_images(self.estimator)  # the loop's frames are the estimator's alone
        full = uses_visibility(self.estimator)  # else visible masks suffice for the ground truth; 2-5x faster
        frame = (w.render_wrist(full_masks=full, images=images, size=self.loop.wrist_image) if self.loop.camera == "wrist"
                 else w.render(full_masks=full, images=images))
        w.render_time += time.perf_counter() - start
        self.estimator.set_frame_context(FrameContext(frame.T_world_cam, float(w.scene.data.time) - t0,
                                                      self.loop.camera, True))
        dets = self.estimate_frame(frame)
        if self.recorder is not None:
            self.recorder.estimate(w, frame, dets, self.loop.camera, float(w.scene.data.time) - t0, images)
        return w.target_pose_in_world(dets, frame.T_world_cam)

    # -- Gymnasium API --------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A new scene. Single (``scene_kind="single"``): the target is ``options["target_obj_id"]``
        or drawn from ``target_obj_ids``. Clutter (``scene_kind="clutter"``): a pile drawn from the
        pool (``options["pool"]``, default ``target_obj_ids``), its target drawn by the pile's target
        rule (``envs.pile``); ``options["pile_state"]`` (an ``envs.pile.PileState`` or its JSON)
        rebuilds the pile a clearing run left instead."""
        super().reset(seed=seed)
        options = dict(options or {})
        w = self.world
        if w.clutter:
            if options.get("target_obj_id") is not None:
                raise EnvConfigError("in clutter the target is drawn by the pile's target rule (envs.pile); give the "
                                     "pool (options['pool']), not a target")
            state = options.get("pile_state")
            if isinstance(state, str):
                state = PileState.from_json(state)
            scene_rng = pile_generator(self.np_random)
            est_seed = int(self.np_random.integers(2**63 - 1))
            w.build_pile(scene_rng, options.get("pool") or self.target_obj_ids, state)
            target = w.scene.objects[w.target_k].obj_id
        else:
            target, scene_rng = choose_target(self.np_random, self.target_obj_ids, options)
            est_seed = int(self.np_random.integers(2**63 - 1))
            w.build(scene_rng, target)
        if self.estimator is not None:
            self.estimator.reset(est_seed)
        # in clutter an estimated episode's collision scene reads the depth image
        images = (self.observe_images or reads_images(self.estimator)
                  or (w.clutter and not plans_in_truth(self.estimator) and w.config.clutter.obstacles.reads_depth))
        self._frame = w.render(full_masks=self.full_masks or uses_visibility(self.estimator), images=images)
        self._frames = []
        self._grab()
        if self.recorder is not None:
            self.recorder.scene(w, self._frame)
        self._done = False
        self.last_attempt = None
        info = {"target_obj_id": int(target), "target_name": w.scene.objects[w.target_k].name, **w.placement_info}
        return self._observe(self._frame), info

    def step(self, action):
        if self._done:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        w, frame = self.world, self._frame
        closed = self.loop.closed and self.estimator is not None
        w.render_time = 0.0
        if self.estimator is not None:
            self.estimator.set_frame_context(FrameContext(frame.T_world_cam, 0.0, "scene", closed))
            dets = self.estimate_frame(frame)
        else:
            dets = detections_from_action(action, w.scene.objects[w.target_k].obj_id)
        recorder = self.recorder
        if recorder is not None:
            recorder.estimate(w, frame, dets, "scene", 0.0, bool(frame.images))
        t0 = float(w.scene.data.time)
        observe = (lambda: self._observe_loop(t0)) if closed else None
        grab_every = max(1, int(round(1.0 / (self.metadata["render_fps"] * w.config.execution.control_dt))))
        counter = {"n": 0}

        def on_step():
            counter["n"] += 1
            if counter["n"] % grab_every == 0:
                self._grab()

        def on_recorded_step():
            recorder.step(w)
            if self.render_mode == "rgb_array_list":
                on_step()

        hook = on_recorded_step if recorder is not None else on_step if self.render_mode == "rgb_array_list" else None
        result = w.attempt(dets, on_control_step=hook, frame=frame, truth_scene=plans_in_truth(self.estimator),
                           loop=self.loop, observe=observe)
        if recorder is not None:
            recorder.attempt(w, result)
        self.last_attempt = result
        info = result.as_info()
        reward = 1.0 if result.success else 0.0
        info["reward_success"] = reward
        info[SUCCESS_INFO_KEY] = bool(reward)
        self._done = True
        # without observe_images, the reset's frame again (copied: Gymnasium wants new arrays per
        # call): nobody reads a post-attempt image
        if info["outcome"] != "unstable" and self.observe_images:
            obs = self._observe()
        else:
            obs = {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in self._observe(frame).items()}
        return obs, reward, True, False, info

    def render(self):
        if self.render_mode is None or self.world.scene is None:
            return None
        if self.render_mode == "rgb_array":
            return self.world.render_viewer()
        frames, self._frames = self._frames, []
        return frames

    def close(self) -> None:
        self.world.close()
        if self.estimator is not None:
            self.estimator.close()


def reads_images(estimator) -> bool:
    """Whether ``estimator`` may look at the ``rgb`` / ``depth`` it is given
    (``Estimator.reads_images``); None (no estimator: the pose comes with the action) reads the
    observation's."""
    return estimator is None or bool(estimator.reads_images)


def uses_visibility(estimator) -> bool:
    """Whether ``estimator``'s true detections must carry ``visib_fract``
    (``Estimator.uses_visibility``), so its frames are rendered with the full silhouettes."""
    return estimator is not None and bool(estimator.uses_visibility)


def plans_in_truth(estimator) -> bool:
    """Whether a clutter grasp driven by ``estimator`` is planned in the true collision scene
    (``Estimator.plans_in_truth``: the oracle alone); None (a pose given with the action): no."""
    return estimator is not None and bool(estimator.plans_in_truth)


ACTION_KEYS = ("detected", "R_cam_obj", "t_cam_obj")


def _action_array(action, key: str, shape: tuple[int, ...]) -> np.ndarray:
    """``action[key]`` as a float64 array of ``shape``, or a ``ValueError`` naming the key."""
    value = np.asarray(action[key])
    if value.dtype.kind not in "biuf":
        raise ActionError(f"action[{key!r}] must be a real number array of shape {shape}, found dtype {value.dtype}")
    if value.shape != shape:
        raise ActionError(f"action[{key!r}] must have shape {shape}, found {value.shape}")
    return value.astype(np.float64)


def detections_from_action(action, obj_id: int) -> list[Detection]:
    """The task env's Dict action -> a list with one Detection of ``obj_id`` (or none).

    Raises ``ActionError`` (a ``ValueError``) naming the key for a malformed action: not a
    mapping, a key missing or unknown, a shape other than the space's, a non-numeric dtype,
    ``detected`` not 0 or 1. Non-finite or non-rotation poses are not malformed: they reach
    the attempt, which ends as ``invalid_estimate`` (``t6d.detection.pose_problem``)."""
    if isinstance(action, (list, tuple)) and all(isinstance(d, Detection) for d in action):
        return list(action)
    if not isinstance(action, Mapping):
        raise ActionError(f"the action must be a dict with keys {ACTION_KEYS} (or a list of Detections), "
                          f"found {type(action).__name__}")
    missing = [k for k in ACTION_KEYS if k not in action]
    unknown = sorted(str(k) for k in action if k not in ACTION_KEYS)
    if missing or unknown:
        raise ActionError(f"the action must have exactly the keys {ACTION_KEYS}; missing {missing}, unknown {unknown}")
    detected = _action_array(action, "detected", ())
    if detected not in (0.0, 1.0):
        raise ActionError(f"action['detected'] must be 0 or 1, found {detected}")
    R = _action_array(action, "R_cam_obj", (3, 3))
    t = _action_array(action, "t_cam_obj", (3,))
    if not detected:
        return []
    return [Detection(int(obj_id), 1.0, Pose(R, t))]


def action_from_detections(detections: list[Detection], obj_id: int) -> dict:
    """The target's detection (``t6d.detection.select_target_detection``) as the task env's Dict
    action (``detected=0`` if none)."""
    d = select_target_detection(detections, obj_id)
    if d is None:
        return {"detected": 0, "R_cam_obj": np.eye(3), "t_cam_obj": np.zeros(3)}
    return {"detected": 1, "R_cam_obj": d.R.copy(), "t_cam_obj": d.t.copy()}
