"""One benchmark episode's record, typed: what ``benchmark.worker.run_episode`` returns (as a
dict, one JSON line of ``records.jsonl``) and what ``benchmark.report`` reads.

The one way an episode becomes a record is :meth:`EpisodeRecord.from_info` (the task env's
``info`` of the attempt) or :meth:`EpisodeRecord.failed` (the estimator raised, e.g. a served
estimator that is gone: outcome ``estimator_error``, no pose). Units: errors [m] but
``trans_err_mm`` [mm] and ``rot_err_deg`` [deg]; times [s]. ``None`` where there was no pose
(strict JSON; the report counts it as an infinite error). Records are functions of the episode
(``EpisodeSpec``) but for :data:`benchmark.grid.TIMING_FIELDS`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from benchmark.grid import EpisodeSpec
from envs.motion import TargetMotion
from envs.outcome import Outcome
from sim.jsonsafe import finite_or_none
from sim.units import m_to_mm


@dataclass(frozen=True)
class EpisodeRecord:
    """One grasp attempt of the benchmark.

    Identity: ``key`` (``EpisodeSpec.key``), ``estimator`` (its label), ``kind``, ``refine``,
    ``source`` (a plug-in's import path, a replayed CSV, a server's address; else ""),
    ``depth_noise``, ``rgb_noise`` (the sensor noise settings, ``"off"`` for exact images), ``trans_sigma_mm`` / ``rot_sigma_deg`` (None when not finite),
    ``noise_family`` / ``noise_level`` (``EstimatorSpec.noise``: a structured family and its level
    [mm or deg], ``iso_t`` / ``iso_r`` / ``iso`` for the isotropic Gaussian, "" / 0 for the oracle),
    ``robot``, ``gripper``, ``obj_id``, ``object``, ``seed``, ``symmetric``, ``diameter`` [m] (the
    object model's, for ADD(-S) 0.1d).
    Pose: ``score`` of the detection used, ``add``, ``adds``, ``add_s`` (ADD-S for a symmetric
    object, else ADD) [m], ``rot_err_deg`` [deg], ``trans_err_mm`` [mm]; its split
    (``t6d.metrics.PoseErrors``): ``trans_ray_mm`` (signed, along the camera ray through the true
    origin, > 0 = too far) and ``trans_lateral_mm`` (across it) [mm], ``rot_axis_obj`` (the
    rotation error's unit axis in the object frame, None when there is none), ``pad_err_mm`` (the
    pose error at the pads of the grasp planned from the true pose, ``envs.world.ReferenceGrasp``;
    None when that object has no feasible grasp) [mm].
    Task: ``outcome`` (an ``envs.outcome.Outcome`` value), ``success``, ``detail``,
    ``admits_grasp`` (the target's resting pose admits a grasp), ``n_feasible_grasps``,
    ``sim_time`` [s] simulated.
    Scene: ``scene`` (``single`` or ``clutter``), ``task`` (``pick`` or ``clear``); in clutter
    (None in single) ``n_objects`` (in the pile), ``target_visib_fract`` (BOP's), ``n_touching``
    (objects in contact with the target at rest), ``scene_seed`` (the pile's seed), ``redraws``
    (piles drawn before one had a target, ``envs.pile``), ``fell_off`` (objects dropped from the
    pile because they fell off the table while it settled), ``n_obstacle_points`` (the collision
    scene planned in), ``neighbour_max_push_mm`` (the largest displacement of any other object
    during the attempt [mm]), ``neighbours_off_table``, ``touched_neighbour`` (the gripper touched
    another object before closing), ``collision_with`` (``target`` or ``neighbour`` when the
    outcome is ``collision``: whether the gripper hit a neighbour first).
    Clearing (``task == "clear"``): ``attempt`` (index in the sequence), ``objects_left`` (after
    this attempt's lifted and fallen objects are removed) and their ids ``left_obj_ids``,
    ``failures`` (failed attempts in a row),
    ``max_attempts``, ``sequence_end`` (why the sequence ended after this attempt: ``cleared``,
    ``two_failures``, ``max_attempts``, ``no_target`` (objects left, none qualifies), or None: it
    goes on), ``pile_state`` (the ``envs.pile.PileState`` JSON the next attempt starts from).
    Loop (``benchmark.grid.EpisodeSpec``, ``envs.closed_loop``): ``loop`` (``open`` or ``closed``),
    ``camera`` (``scene`` or ``wrist``) and ``wrist_image`` (its size, ``320x240`` or ``640x480``; None
    without it), ``replan_hz`` [Hz] (closed loops; else None), ``filter``,
    ``motion`` (the target's, ``none`` / ``slide:V`` / ``push:V``), its ``motion_speed`` [m/s],
    ``motion_direction_deg`` (the seeded direction over the table, from world x about z [deg]) and
    ``push_time`` (a push's moment after the first image [s]),
    ``latency_ms`` (the estimator's latency in sim time [ms], where it matters, else None),
    ``n_estimates`` (frames estimated, the first image's included), ``n_replans`` (grasps planned
    again because the target moved), ``grasp_switches`` (re-plans that chose another grasp),
    ``time_to_grasp`` (sim time from the first image to the fingers closed [s]; None when the
    attempt did not get there), the errors of the last pose a grasp was planned from against the
    true pose then: ``last_add_s`` [m], ``last_trans_err_mm``, ``last_rot_err_deg`` (an open
    loop's are the first estimate's; the pose fields above are always the first estimate's).
    Timings: ``estimate_time`` (the estimator's calls), ``plan_time`` (collision scene and
    planning), ``render_time`` (a closed loop's frames) and ``wall_time`` (the attempt) [s];
    ``reported_time``: the time the estimator reports itself [s] (a replayed CSV's time column;
    a function of the episode, so not a timing field), None when it reports none.
    """

    key: str
    estimator: str
    kind: str
    refine: str
    source: str
    depth_noise: str
    rgb_noise: str
    trans_sigma_mm: float | None
    rot_sigma_deg: float | None
    robot: str
    gripper: str
    obj_id: int
    object: str
    seed: int
    symmetric: bool
    score: float | None
    add: float | None
    adds: float | None
    add_s: float | None
    rot_err_deg: float | None
    trans_err_mm: float | None
    outcome: str
    success: bool
    detail: str
    admits_grasp: bool | None
    n_feasible_grasps: int
    sim_time: float
    estimate_time: float
    wall_time: float
    reported_time: float | None = None
    noise_family: str = ""
    noise_level: float | None = None
    trans_ray_mm: float | None = None
    trans_lateral_mm: float | None = None
    rot_axis_obj: list[float] | None = None
    pad_err_mm: float | None = None
    diameter: float | None = None
    plan_time: float = 0.0
    scene: str = "single"
    task: str = "pick"
    n_objects: int | None = None
    target_visib_fract: float | None = None
    n_touching: int | None = None
    scene_seed: int | None = None
    redraws: int | None = None
    fell_off: int | None = None
    n_obstacle_points: int | None = None
    neighbour_max_push_mm: float | None = None
    neighbours_off_table: int | None = None
    touched_neighbour: bool | None = None
    collision_with: str | None = None
    attempt: int | None = None
    objects_left: int | None = None
    left_obj_ids: list[int] | None = None
    failures: int | None = None
    max_attempts: int | None = None
    sequence_end: str | None = None
    pile_state: str | None = None
    loop: str = "open"
    camera: str = "scene"
    wrist_image: str | None = None
    replan_hz: float | None = None
    filter: str = "none"
    motion: str = "none"
    motion_speed: float = 0.0
    motion_direction_deg: float | None = None
    push_time: float | None = None
    latency_ms: float | None = None
    n_estimates: int = 1
    n_replans: int = 0
    grasp_switches: int = 0
    time_to_grasp: float | None = None
    last_add_s: float | None = None
    last_trans_err_mm: float | None = None
    last_rot_err_deg: float | None = None
    render_time: float = 0.0

    @classmethod
    def _identity(cls, spec: EpisodeSpec, label: str, robot: str, gripper: str, obj) -> dict[str, Any]:
        e = spec.estimator
        family, level = e.noise
        return dict(key=spec.key, estimator=label, kind=e.kind, refine=e.refine, source=e.source,
                    noise_family=family, noise_level=level,
                    depth_noise=spec.depth_noise, rgb_noise=spec.rgb_noise, trans_sigma_mm=finite_or_none(e.trans_sigma_mm),
                    rot_sigma_deg=finite_or_none(e.rot_sigma_deg), robot=robot, gripper=gripper,
                    obj_id=int(spec.obj_id if spec.scene == "single" else obj.obj_id), object=obj.name,
                    seed=int(spec.seed), symmetric=bool(obj.symmetric),
                    diameter=float(obj.diameter), scene=spec.scene, task=spec.task,
                    scene_seed=int(spec.seed) if spec.scene == "clutter" else None,
                    attempt=int(spec.attempt) if spec.task == "clear" else None,
                    loop=spec.loop, camera=spec.camera,
                    wrist_image=spec.wrist_image if spec.loop == "closed" and spec.camera == "wrist" else None,
                    replan_hz=spec.replan_hz if spec.loop == "closed" else None,
                    filter=spec.filter, motion=spec.motion, motion_speed=TargetMotion.parse(spec.motion).speed,
                    latency_ms=spec.latency_ms if spec.uses_latency else None)

    @classmethod
    def from_info(cls, spec: EpisodeSpec, info: dict[str, Any], reward: float, *, label: str, robot: str,
                  gripper: str, obj, estimate_time: float, wall_time: float,
                  reported_time: float | None = None, plan_time: float = 0.0,
                  render_time: float = 0.0) -> EpisodeRecord:
        """The record of an attempt from the task env's ``info`` and ``reward``; ``obj`` is the
        target's ``sim.object_model.ObjectModel``."""
        errors = info.get("errors") or {}
        add, adds = errors.get("add"), errors.get("adds")
        trans = errors.get("translation_error")
        admits = info.get("placement_admits_grasp")
        axis = errors.get("rotation_axis_obj")
        return cls(**cls._identity(spec, label, robot, gripper, obj),
                   score=info.get("score"), add=add, adds=adds, add_s=adds if obj.symmetric else add,
                   rot_err_deg=errors.get("rotation_error_deg"), trans_err_mm=_mm(trans),
                   trans_ray_mm=_mm(errors.get("translation_along_ray")),
                   trans_lateral_mm=_mm(errors.get("translation_lateral")),
                   rot_axis_obj=None if axis is None else [float(v) for v in axis],
                   pad_err_mm=_mm(errors.get("pad_error")),
                   outcome=str(Outcome(info["outcome"])), success=bool(reward > 0), detail=str(info.get("detail", "")),
                   admits_grasp=None if admits is None else bool(admits),
                   n_feasible_grasps=int(info.get("n_feasible_grasps") or 0),
                   sim_time=float(info.get("sim_time") or 0.0),
                   estimate_time=round(estimate_time, 4), wall_time=round(wall_time, 3),
                   plan_time=round(float(plan_time), 4),
                   reported_time=None if reported_time is None else float(reported_time),
                   render_time=round(float(render_time), 4), **cls._loop(info, obj),
                   **(cls._clutter(info) if spec.scene == "clutter" else {}))

    @staticmethod
    def _loop(info: dict[str, Any], obj) -> dict[str, Any]:
        """The loop fields of the task env's ``info`` (``envs.world.GraspWorld.attempt``)."""
        last = info.get("last_errors") or {}
        add, adds = last.get("add"), last.get("adds")
        ttg = info.get("time_to_grasp")
        return dict(n_estimates=int(info.get("n_estimates") or 1), n_replans=int(info.get("n_replans") or 0),
                    grasp_switches=int(info.get("grasp_switches") or 0),
                    time_to_grasp=None if ttg is None else round(float(ttg), 4),
                    last_add_s=adds if obj.symmetric else add, last_trans_err_mm=_mm(last.get("translation_error")),
                    last_rot_err_deg=last.get("rotation_error_deg"),
                    motion_direction_deg=info.get("motion_direction_deg"), push_time=info.get("push_time"))

    @staticmethod
    def _clutter(info: dict[str, Any]) -> dict[str, Any]:
        """The clutter fields of the task env's ``info`` (``envs.world.GraspWorld.build_pile``, ``.attempt``)."""
        def opt(key, kind):
            v = info.get(key)
            return None if v is None else kind(v)
        return dict(n_objects=opt("n_objects", int), target_visib_fract=opt("target_visib_fract", float),
                    n_touching=opt("n_touching", int), redraws=opt("redraws", int), fell_off=opt("fell_off", int),
                    n_obstacle_points=opt("n_obstacle_points", int),
                    neighbour_max_push_mm=_mm(info.get("neighbour_max_push")),
                    neighbours_off_table=opt("neighbours_off_table", int),
                    touched_neighbour=opt("touched_neighbour", bool), collision_with=info.get("collision_with"))

    @classmethod
    def failed(cls, spec: EpisodeSpec, error: Exception, *, label: str, robot: str, gripper: str, obj,
               estimate_time: float, wall_time: float, scene_info: dict[str, Any] | None = None) -> EpisodeRecord:
        """The record of an attempt whose estimator raised ``error``: outcome ``estimator_error``,
        nothing executed, no pose. ``scene_info``: the reset's info (a pile's fields)."""
        return cls(**cls._identity(spec, label, robot, gripper, obj),
                   score=None, add=None, adds=None, add_s=None, rot_err_deg=None, trans_err_mm=None,
                   outcome=str(Outcome.ESTIMATOR_ERROR), success=False, detail=f"{type(error).__name__}: {error}",
                   admits_grasp=None, n_feasible_grasps=0, sim_time=0.0,
                   estimate_time=round(estimate_time, 4), wall_time=round(wall_time, 3),
                   **(cls._clutter(scene_info or {}) if spec.scene == "clutter" else {}))

    def to_dict(self) -> dict[str, Any]:
        """The JSON line (plain types only)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EpisodeRecord:
        """From a JSON line; fields added after it was written get their defaults (empty
        strings, None, 0)."""
        defaults = {"refine": "", "source": "", "depth_noise": "off", "rgb_noise": "off", "robot": "2f85", "gripper": "", "detail": "",
                    "admits_grasp": None, "n_feasible_grasps": 0, "sim_time": 0.0, "estimate_time": 0.0,
                    "score": None}
        names = {f.name for f in fields(cls)}
        return cls(**{**defaults, **{k: v for k, v in d.items() if k in names}})


def _mm(value_m: float | None) -> float | None:
    """[m] -> [mm] (None stays None)."""
    return None if value_m is None else float(m_to_mm(value_m))
