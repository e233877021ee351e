"""One benchmark episode in a worker process: one grasp attempt of ``t6d/YCBGraspTask-v2`` per
(estimator, object, seed), scored by its pose errors and by whether it lifted the object.

Each worker process keeps one task env and one estimator per estimator spec; the episode's
seed fixes the scene, the images and the estimator's noise, so an episode's record is the same
whichever worker runs it.
"""

from __future__ import annotations

import os
import time

from benchmark import bop_scores
from benchmark.grid import EpisodeSpec, EstimatorSpec

_WORKER: dict = {}


def init_worker(models_dir: str | None = None, device: str = "cpu", torch_threads: int = 1,
                robot: str = "2f85", gripper: str = "auto", reported_ungraspable: tuple[str, ...] = (),
                gripper_model: str = "2f85", record=None) -> None:
    """Per-process setup: the object library, the device, the robot and the gripper
    (``envs.world_config.WorldConfig.robot`` / ``.gripper`` / ``.gripper_model``) and few torch threads -- the renderer and
    the network share two cores, and oversubscribing them made a forward pass 3-15x slower.
    ``reported_ungraspable``:
    objects the parent process found without a grasp set and already warned about
    (``envs.grasp_sets.ungraspable_objects``), so no worker warns again. ``record``: (a
    ``benchmark.recording.RecordChoice``, the folder) -- which episodes get a Rerun recording, and where."""
    from envs.grasp_sets import mark_reported

    mark_reported(reported_ungraspable)
    _WORKER.clear()
    _WORKER.update(models_dir=models_dir, device=device, robot=robot, gripper=gripper, gripper_model=gripper_model,
                   record=record)
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import torch

        torch.set_num_threads(torch_threads)
    except ImportError:
        pass


def library():
    """The worker's object library (``models_dir`` of :func:`init_worker`, else
    ``$T6D_MODELS_DIR`` or the stand-ins), loaded once."""
    if "library" not in _WORKER:
        from sim.objects import ObjectLibrary

        path = _WORKER.get("models_dir")
        _WORKER["library"] = ObjectLibrary.load(path) if path else ObjectLibrary.from_env()
    return _WORKER["library"]


def task_env(depth_noise: str = "off", rgb_noise: str = "off", scene=None, motion=None, task=None,
             export: bool = False):
    """The worker's task env for ``depth_noise`` (a ``sim.depth_noise`` label), ``rgb_noise`` (a
    ``sim.rgb_noise`` label), the scene kind ``scene`` (``benchmark.scenarios``; default the single
    scene: its ``world_options`` say what the world builds, a pile's collision scene included), the
    target's ``motion`` (``benchmark.scenarios.motion.Motion``; default still) and the ``task``
    (default the pick; its ``world_options``), built once per (depth noise, RGB noise, the scene's
    and the task's ``env_key``, motion, export); the episode sets its loop
    (``task.loop``). The benchmark reads only the attempt (``task.last_attempt``), so its env renders only what
    the estimator and the planner read (``observe_images=False``); ``export``: every frame in full,
    images and unoccluded silhouettes (what ``benchmark.export`` writes)."""
    from benchmark.scenarios.motion import Motion
    from benchmark.scenarios.pick import Pick
    from benchmark.scenarios.single import SingleObject

    scene, motion, task = scene or SingleObject(), motion or Motion(), task or Pick()
    envs_by_noise = _WORKER.setdefault("envs", {})
    key = (depth_noise, rgb_noise, export, scene.env_key(), task.env_key(), motion.label)
    if key not in envs_by_noise:
        import gymnasium

        import envs  # noqa: F401  (registers the ids)

        from envs.world_config import WorldConfig
        from sim.depth_noise import parse_depth_noise
        from sim.rgb_noise import parse_rgb_noise

        config = WorldConfig(robot=_WORKER.get("robot", "2f85"), gripper=_WORKER.get("gripper", "auto"),
                             gripper_model=_WORKER.get("gripper_model", "2f85"),
                             depth_noise=parse_depth_noise(depth_noise), rgb_noise=parse_rgb_noise(rgb_noise),
                             motion=motion.target_motion, **scene.world_options(), **task.world_options())
        envs_by_noise[key] = gymnasium.make("t6d/YCBGraspTask-v2", library=library(), estimator="oracle",
                                            config=config, observe_images=export, full_masks=export)
    return envs_by_noise[key]


def _estimator(spec: EstimatorSpec):
    cache = _WORKER.setdefault("estimators", {})
    if spec not in cache:
        from t6d.estimators import make_estimator, parse_estimator_args

        kwargs: dict = {"library": library()}
        if spec.kind == "noisy" and spec.family:
            kwargs.update(family=spec.family, level=spec.level)
        elif spec.kind == "noisy":
            kwargs.update(translation_sigma_mm=spec.trans_sigma_mm, rotation_sigma_deg=spec.rot_sigma_deg)
        elif spec.kind == "t6d":
            from t6d.checkpoint import load_model

            device = _WORKER.get("device", "cpu")
            kwargs.update(model=load_model(spec.checkpoint, device=device), device=device,
                          score_threshold=spec.score_threshold)  # t6d+zoom: spec.name carries the zoom
        elif spec.kind in ("plugin", "errors"):
            kwargs.update(parse_estimator_args(spec.args))
        cache[spec] = make_estimator(spec.name, **kwargs)
    return cache[spec]


class EstimatorCallError(Exception):
    """The estimator raised inside an episode (``__cause__`` is what it raised)."""


class _TimedEstimator:
    """Forwards to an estimator and adds up the wall time of its ``estimate`` calls [s]
    (kept out of the env's info, which must be identical across identical episodes); what
    the estimator raises comes out as :class:`EstimatorCallError`, so an episode tells an
    estimator's failure (recorded, the run goes on) from the harness's own (a bug: raised).
    Everything else, what the estimator declares it needs included (``Estimator.reads_images``,
    ``plans_in_truth``, ``uses_ground_truth``), is the inner estimator's."""

    def __init__(self, inner) -> None:
        self.inner, self.seconds = inner, 0.0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def estimate(self, rgb, depth, K):
        start = time.perf_counter()
        try:
            return self.inner.estimate(rgb, depth, K)
        except Exception as e:
            raise EstimatorCallError(str(e)) from e
        finally:
            self.seconds += time.perf_counter() - start


def _reset_args(spec: EpisodeSpec) -> dict:
    """The task env's ``reset`` keywords of the episode ``spec``: the scene's (its seed and options),
    as the task changes them."""
    return spec.task.reset_args(spec.scene.reset_args(spec.seed))


def run_episode(spec: EpisodeSpec) -> dict:
    """One grasp attempt -> its record (``benchmark.record.EpisodeRecord``, as a dict). The
    estimator learns the episode's BOP ids first (``Estimator.set_frame_id``: scene_id = obj_id,
    im_id = seed, the mapping of ``t6d bench export``; a clutter pile: scene_id 0); when it
    raises, the record's outcome is ``estimator_error``. A clutter episode draws its pile from
    its pool; the task finishes the record (an attempt of a clearing run says how its sequence goes
    on, ``benchmark.scenarios.clear``). With a recording choice (``init_worker(record=...)``) the
    episode is logged while it runs and its ``.rrd`` kept when the choice wants its record
    (``benchmark.recording``); without one nothing of it runs."""
    if not _WORKER:
        init_worker()
    env = task_env(spec.depth_noise, rgb_noise=spec.rgb_noise, scene=spec.scene, motion=spec.motion, task=spec.task)
    task = env.unwrapped
    task.loop = spec.loop_config  # a wrist camera the robot has no mount for: the env's one-line error
    inner = _estimator(spec.estimator)
    inner.set_frame_id(*spec.scene.frame_id(spec.seed))
    task.estimator = timed = _TimedEstimator(inner)
    record = _WORKER.get("record")
    if record is None:
        return _episode(spec, env, task, inner, timed)
    from benchmark.recording import EpisodeRecorder, recording_path

    choice, folder = record
    task.recorder = recorder = EpisodeRecorder(recording_path(folder, spec.key), spec.key)
    kept = False
    try:
        out = _episode(spec, env, task, inner, timed)
        kept = recorder.finish(out, keep=choice.wants(out)) is not None
        return out
    finally:
        task.recorder = None
        if not kept:
            recorder.discard()


def _episode(spec: EpisodeSpec, env, task, inner, timed) -> dict:
    """:func:`run_episode`'s episode on its prepared env: reset, step, the record."""
    from benchmark.record import EpisodeRecord

    start = time.perf_counter()
    _, reset_info = env.reset(**_reset_args(spec))
    obj = library().by_id(int(reset_info["target_obj_id"]))
    ident = dict(label=spec.estimator.label, robot=_WORKER.get("robot", "2f85"), gripper=task.world.gripper.label,
                 obj=obj)
    seen = None if task.world.clutter and not task.world.placement.settled else bop_scores.capture(task.world, task.frame)
    try:
        env.step(0)
    except EstimatorCallError as e:
        record = EpisodeRecord.failed(spec, e.__cause__, estimate_time=timed.seconds,
                                      wall_time=time.perf_counter() - start, scene=task.world.placement, **ident)
    else:
        record = EpisodeRecord.from_attempt(spec, task.last_attempt, estimate_time=timed.seconds,
                                            wall_time=time.perf_counter() - start, reported_time=inner.reported_time,
                                            plan_time=task.world.plan_time, render_time=task.world.render_time,
                                            transfer=inner.error_source(obj.obj_id),
                                            bop=_bop_fields(seen, obj, task.last_attempt), **ident)
    return spec.task.finish(record, spec, task.world).to_dict()


def _bop_fields(seen, obj, result) -> dict:
    """The record's BOP errors of the attempt's first estimate (``benchmark.bop_scores``), scored on
    the frame ``seen`` captured before the attempt; none for a pile that did not settle."""
    if seen is None:
        return {}
    from sim.pose import Pose

    scorer = _WORKER.setdefault("bop_scorer", bop_scores.BopScorer())
    used = result.estimate.T_cam_obj_used
    T_est = None if used is None else Pose.from_matrix(used)
    return scorer.score(seen, obj, T_est, Pose.from_matrix(result.T_cam_obj_gt))


def measure_latency(spec: EpisodeSpec, calls: int = 5) -> list[float]:
    """Wall times [s] of ``calls`` estimates of ``spec``'s estimator on the first image of the
    episode ``spec`` (after one call to warm it up), in this process: ``benchmark.latency``'s
    calibration. The ground truth and the frame's context are set as in an episode."""
    from t6d.estimators import FrameContext

    if not _WORKER:
        init_worker()
    env = task_env(spec.depth_noise, rgb_noise=spec.rgb_noise, scene=spec.scene, motion=spec.motion, task=spec.task)
    task = env.unwrapped
    estimator = _estimator(spec.estimator)
    estimator.set_frame_id(*spec.scene.frame_id(spec.seed))
    task.estimator = estimator
    env.reset(**_reset_args(spec))
    frame, world = task.frame, task.world
    times = []
    for i in range(calls + 1):
        estimator.set_frame_context(FrameContext(frame.T_world_cam, 0.0, "scene", spec.loop.closed))
        estimator.set_ground_truth(world.ground_truth(frame))
        start = time.perf_counter()
        estimator.estimate(frame.rgb, frame.depth, frame.K)
        if i:
            times.append(time.perf_counter() - start)
    return times


def available_objects(models_dir: str | None = None) -> list[int]:
    init_worker(models_dir)
    return library().obj_ids

