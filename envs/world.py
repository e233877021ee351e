"""The machinery both environments share: build a seeded, settled grasp scene around a target,
render it, turn detections into a grasp, execute it, and report what happened.

World frame z up, metres; ``T_world_cam`` is the OpenCV scene camera; estimates arrive as
``T_cam_obj`` and become ``T_world_obj = T_world_cam @ T_cam_obj``. Ground truth is read only
to feed oracle estimators (explicitly, through ``Estimator.set_ground_truth``) and to score.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from typing import Any

import numpy as np

from envs.world_config import WorldConfig
from envs.robots.geometry import DEFAULT_FORCE_LIMIT, HandGeometry
from envs.robots.gripper import GripperHandles, resolve_gripper
from envs.attempt_result import (AttemptResult, EstimateFacts, ExecutionFacts, LoopFacts, MotionFacts, SceneFacts,
                                  InsertFacts, NeighbourFacts, PlaceFacts, PlanFacts)
from envs.closed_loop import ClosedLoop, LoopConfig
from envs.grasp_execution import GraspExecutor, GraspTrace
from envs.object_prep import ObjectPrep, ObjectPrepCache, prepare
from envs.motion import BELT_THICKNESS, MotionDriver, MotionPlan, add_belt
from envs.outcome import Outcome
from envs.pile_scenes import PileScenes
from envs.place_execution import PlaceExecutor, PlaceTrace
from envs.place_goal import PlaceGoal
from envs.tray import Tray, add_tray, tray_body
from envs.planner import GraspPlanner, ReferenceGrasp
from envs.renderers import RendererPool
from envs.robot_scene import build_grasp_scene
from envs.single_scenes import SingleScenes
from envs.robots.wrist_camera import DEFAULT_WRIST_IMAGE, WRIST_DEPTH_NOISE, wrist_intrinsics, wrist_mount
from sim.bop import bbox_xywh_to_xyxy
from sim.camera import sample_viewpoint
from sim.depth_noise import add_depth_noise, frame_with_depth
from sim.rgb_noise import RgbSensor, frame_with_rgb
from sim.objects import ObjectLibrary
from sim.pose import Pose
from sim.render import SceneRenderer
from sim.scene import Scene
from t6d.detection import Detection, target_estimate

log = logging.getLogger(__name__)


_UNSET = object()  # render()'s depth_noise when the world's own is meant


class GraspWorld(SingleScenes, PileScenes):
    """One scene at a time; :meth:`build` replaces it.

    Args:
        library: objects (``None``: ``ObjectLibrary.from_env()``; a path: ``ObjectLibrary.load``).
        config: see :class:`WorldConfig`.
    """

    def __init__(self, library: ObjectLibrary | str | os.PathLike | None = None,
                 config: WorldConfig | None = None) -> None:
        if library is None:
            library = ObjectLibrary.from_env()
        elif not isinstance(library, ObjectLibrary):
            library = ObjectLibrary.load(library)
        self.library = library
        self.config = config or WorldConfig()
        self.gripper = resolve_gripper(self.config.gripper, self.config.menagerie_path, self.config.gripper_model)
        self._prep = ObjectPrepCache()  # LRU, config.prep_cache_size entries
        self.scene: Scene | None = None
        self.renderers = RendererPool()  # the OpenGL contexts, kept across scenes
        self.handles: GripperHandles | None = None
        self.target_k = 0
        self._pile_scene = False  # the current scene is a pile (build_pile): views aim at its centre
        self.planner: GraspPlanner | None = None  # the current scene's (envs.planner)
        self._rgb_sensor: RgbSensor | None = None
        self.placement: SceneFacts | None = None
        self.plan_time = 0.0  # [s] wall time of the last attempt's collision scene and planning
        self.render_time = 0.0  # [s] wall time of the last attempt's closed-loop frames
        self.motion_plan: MotionPlan | None = None
        self.place_goal: PlaceGoal | None = None  # where a place puts the target (config.task.place; single scenes)
        self.tray: Tray | None = None  # an insertion's tray around the goal (config.task.tray)
        self.last_obstacles: np.ndarray | None = None  # the last attempt's collision scene [m, world] (piles)

    @property
    def placement_info(self) -> dict[str, Any]:
        """The scene's facts as the reset's ``info`` keys (``SceneFacts.as_info``; {} before a scene)."""
        return {} if self.placement is None else self.placement.as_info()

    # -- objects ------------------------------------------------------------------------
    def prep(self, obj_id: int) -> ObjectPrep:
        """The object's grasp set, centre of mass and stable poses (``envs.object_prep``),
        computed on first use and kept in an LRU of ``config.prep_cache_size`` objects."""
        cfg = self.config
        return self._prep.get(obj_id, lambda: prepare(self.library.by_id(obj_id), cfg.grasp_set, cfg.placement_config,
                                                      cfg.rank, cfg.scene.collision, self.hand), cfg.prep_cache_size)

    @property
    def hand(self) -> HandGeometry:
        """The gripper's planning geometry (its grasp sets, its collision boxes)."""
        return self.gripper.geometry

    # -- scene --------------------------------------------------------------------------
    def _compile(self, rng: np.random.Generator, obj_ids, poses, park: Pose, belt=None, tray=None) -> Scene:
        """The compiled scene with the robot, at its start posture (the look drawn from ``rng``);
        ``belt``: (centre (x, y) [m], direction (x, y)) of a conveyor belt (``envs.motion``); ``tray``:
        the inner half sides (x, y) [m] of an insertion's tray (``envs.tray``, parked until placed)."""
        cfg = self.config
        base = Pose(np.eye(3), [cfg.panda.base[0], cfg.panda.base[1], cfg.scene.table_top_z])

        def extra(spec):
            if belt is not None:
                add_belt(spec, belt[0], belt[1], cfg.scene.table_top_z)
            if tray is not None:
                add_tray(spec, tray, cfg.task.tray)

        extra = None if belt is None and tray is None else extra
        scene = build_grasp_scene(self.library, rng, cfg.scene, obj_ids, poses, park,
                                  menagerie_path=cfg.menagerie_path, force_limit=cfg.force_limit,
                                  robot=cfg.robot, T_world_robot_base=base, gripper=self.gripper, extra=extra)
        if cfg.robot == "panda":
            from envs.robots.panda import PandaHandles

            self.handles = PandaHandles.from_model(scene.model, scene.data, hand=self.gripper.model)
            self.handles.teleport(scene.model, scene.data, None)  # home posture
        else:
            self.handles = GripperHandles.from_model(scene.model, scene.data, hand=self.gripper.model)
            self.handles.teleport(scene.model, scene.data, park)
        self.planner = GraspPlanner(scene, self.handles, cfg, self.prep, self.library, clutter=self.clutter,
                                    support_z=self.support_z, true_obstacles=lambda k: self.true_obstacles(k))
        return scene

    @property
    def renderer(self) -> SceneRenderer | None:
        """The scene camera's renderer of the current scene (``envs.renderers.RendererPool``)."""
        return self.renderers.scene

    def _make_renderer(self) -> None:
        self.renderers.for_scene(self.scene, self.config.shadows)

    def _finish_build(self, rng: np.random.Generator) -> None:
        """The target's resting pose, the renderer and the sensors' generators, after the scene
        and its camera are final."""
        self.T_world_target_rest = self.scene.T_world_obj(self.target_k)
        self._rest_heights = np.array([self.scene.data.xipos[b][2] for b in self.scene.body_ids])
        if self.renderer is None or self.renderer.scene is not self.scene:  # build_pile made it for the target rule
            self._make_renderer()
        # Drawn after everything above, so the scene does not depend on the noise setting; the
        # colour sensor's generator is a child (rng.spawn does not advance rng).
        self._depth_rng = np.random.default_rng(int(rng.integers(2**63 - 1)))
        self._rgb_sensor = None if self.config.rgb_noise is None else RgbSensor(self.config.rgb_noise, rng.spawn(1)[0])

    @property
    def support_z(self) -> float:
        """[m] height of the surface the target rests on: the table top, or the belt's top."""
        on_belt = self.motion_plan is not None and self.config.motion.on_belt  # a pile has no plan
        return self.config.scene.table_top_z + (BELT_THICKNESS if on_belt else 0.0)

    def aim_camera(self, rng: np.random.Generator) -> None:
        """Put the scene camera at a viewpoint drawn from ``config.viewpoint``, aimed at the
        target's settled position, or in clutter at the pile's centre (``build`` and
        ``build_pile`` call it once; a dataset draws more views)."""
        if self._pile_scene:
            look_at = self.scene.clutter_centre()
        else:
            look_at = self.scene.data.xpos[self.scene.body_ids[self.target_k]].copy()
        self.scene.set_camera(sample_viewpoint(rng, look_at, self.config.viewpoint))

    def noisy_depth(self, depth: np.ndarray) -> np.ndarray:
        """``depth`` [m] with the configured sensor noise (unchanged when there is none)."""
        if self.config.depth_noise is None:
            return depth
        return add_depth_noise(depth, self._depth_rng, self.config.depth_noise)

    def peek_depth(self) -> np.ndarray:
        """(H, W) float32 the scene camera's depth now [m], with the sensor's noise drawn from a copy
        of its generator: the image an image-reading estimator would receive at this moment, for a
        score that needs it (BOP's VSD) in an episode that renders none, without changing anything
        the episode draws later."""
        import copy

        depth = self.renderer.render_depth()
        if self.config.depth_noise is None:
            return depth
        return add_depth_noise(depth, copy.deepcopy(self._depth_rng), self.config.depth_noise)

    def noisy_rgb(self, rgb: np.ndarray) -> np.ndarray:
        """``rgb`` ((H, W, 3) uint8) with the configured colour-sensor noise (unchanged when
        there is none)."""
        return rgb if self._rgb_sensor is None else self._rgb_sensor(rgb)

    def render_wrist(self, full_masks: bool = False, images: bool = True, size: str = DEFAULT_WRIST_IMAGE):
        """The wrist camera's frame (``envs.robots.wrist_camera``: the D405 on the gripper, at the
        hand's current pose, an image of ``size``): the scene camera moved there and given the
        wrist's intrinsics (``sim.scene.Scene.viewed_from``), drawn by a renderer of that size
        (one per scene, its OpenGL context kept across scenes, as the scene camera's); its depth with the D405's noise when the world has depth noise, its RGB with
        the colour sensor's."""
        intr = wrist_intrinsics(size)
        T_world_cam = self.handles.T_world_grasp(self.scene.data) @ wrist_mount(self.gripper.hand)
        with self.scene.viewed_from(T_world_cam, intr):
            return self.render(full_masks=full_masks, images=images, renderer=self.renderers.wrist(self.scene, size, intr, self.config.shadows),
                               depth_noise=WRIST_DEPTH_NOISE if self.config.depth_noise is not None else None)

    def render(self, full_masks: bool = True, images: bool = True, depth_noise=_UNSET, renderer=None):
        """The scene camera's :class:`sim.render.Frame`, its RGB and depth with the configured
        sensor noise (``px_count_valid`` counted on that depth; ``depth_noise``: another sensor's
        model, None = exact; ``renderer``: another ``SceneRenderer`` of the scene, e.g. the wrist
        camera's); ``full_masks=False`` skips the
        unoccluded silhouettes (visible masks only, 2-5x faster); ``images=False`` draws only
        the instance masks (RGB and depth blank, no noise drawn: ``SceneRenderer.render``)."""
        renderer = renderer or self.renderer
        renderer.full_masks = full_masks
        try:
            frame = renderer.render(images=images)
        finally:
            renderer.full_masks = True
        if not images:
            return frame
        if self._rgb_sensor is not None:
            frame = frame_with_rgb(frame, self._rgb_sensor(frame.rgb))
        noise = self.config.depth_noise if depth_noise is _UNSET else depth_noise
        if noise is None:
            return frame
        return frame_with_depth(frame, add_depth_noise(frame.depth, self._depth_rng, noise))

    def close_scene(self) -> None:
        self.renderers.close_scene()
        self.scene = None
        self.planner = None

    def close(self) -> None:
        """:meth:`close_scene`, and free the OpenGL contexts kept across scenes."""
        self.close_scene()
        self.renderers.close()

    # -- images -------------------------------------------------------------------------
    def ground_truth(self, frame) -> list[Detection]:
        """The frame's visible objects as Detections (score 1, box = visible bbox in xyxy, BOP's
        ``visib_fract`` when the frame has the full silhouettes it needs, ``Frame.full_masks``)."""
        out = []
        for gt in frame.objects:
            if gt.px_count_visib <= 0:
                continue
            box = np.array(bbox_xywh_to_xyxy(gt.bbox_visib), dtype=np.float64)
            out.append(Detection(gt.obj_id, 1.0, gt.T_cam_obj, box, gt.visib_fract if frame.full_masks else None))
        return out

    def render_viewer(self, width: int = 640, height: int = 480) -> np.ndarray:
        """(H, W, 3) uint8 image of the free ``viewer`` camera (not the estimator's camera)."""
        return self.renderers.viewer(self.scene, width, height)

    # -- one attempt --------------------------------------------------------------------
    def target_pose_in_world(self, detections: list[Detection], T_world_cam: Pose | None = None) -> Pose | None:
        """``T_world_obj`` of the target's usable estimate (``t6d.detection.target_estimate``,
        mapped through ``T_world_cam``, the pose of the camera whose frame was estimated;
        default the scene camera's), or None when there is none."""
        est = target_estimate(detections, self.scene.objects[self.target_k].obj_id)
        if not est.usable:
            return None
        return (self.scene.T_world_cam if T_world_cam is None else T_world_cam) @ est.T_cam_obj

    def reference_grasp(self) -> ReferenceGrasp | None:
        """The grasp planned from the target's *true* resting pose -- the one the oracle
        executes -- in the target's object frame, or None when no grasp is feasible for it
        (``envs.planner.GraspPlanner.reference_grasp``, once per scene). It defines the grasp axes
        of the structured noise families (``t6d.estimators.StructuredNoiseEstimator``) and the
        pose error at the pads (``t6d.metrics.PoseErrors.pad_err``)."""
        return self.planner.reference_grasp(self.target_k, self.T_world_target_rest)

    def attempt(self, detections: list[Detection], on_control_step=None, frame=None, truth_scene: bool = False,
                loop: LoopConfig | None = None, observe=None) -> AttemptResult:
        """Pick the target's estimate (``t6d.detection.target_estimate``), plan from it, execute, classify:
        what the attempt measured (``envs.attempt_result.AttemptResult``; ``as_info()`` is the env's info).
        An unusable estimate (``t6d.detection.pose_problem``) ends as ``invalid_estimate``, errors missing.

        In clutter the grasp is planned among the neighbours (:mod:`envs.obstacles`): with ``truth_scene``
        (the oracle) in the true collision scene, else in the one made from ``frame``'s depth image and the
        detections alone (``config.clutter.obstacles``); a refused or colliding grasp asks whether that
        scene was the cause (:meth:`_truth_would_lift`). A pile that did not settle ends as ``unstable``.
        ``self.plan_time``: the wall time of the collision scene and planning [s] (not in the result).

        ``loop`` (``envs.closed_loop.LoopConfig``, None: the open loop without latency): a closed
        loop re-estimates during the reach through ``observe()`` (a frame of the loop's camera
        now -> the target's world pose or None) and re-plans (``envs.closed_loop.ClosedLoop``);
        the hand first waits the loop's latency for the first estimate (an open loop too when
        the target moves, ``config.motion``, which starts now)."""
        import time

        from t6d import metrics

        scene, k = self.scene, self.target_k
        obj = scene.objects[k]
        T_world_cam = scene.T_world_cam
        T_cam_gt = T_world_cam.inverse() @ self.T_world_target_rest
        head = dict(target_obj_id=obj.obj_id, target_name=obj.name, T_cam_obj_gt=T_cam_gt.as_matrix(),
                    scene=self.placement)
        miss = EstimateFacts(len(detections), metrics.PoseErrors.miss(float("nan")))
        est = target_estimate(detections, obj.obj_id)
        self.plan_time, self.last_obstacles = 0.0, None
        if self.clutter and not self.placement.settled:
            return AttemptResult(Outcome.UNSTABLE, f"the pile did not settle in {self.config.scene.max_settle_time:g} "
                                 "s; nothing executed", estimate=miss, **head)
        if est.detection is None:
            return AttemptResult(Outcome.NO_DETECTION, "the estimator returned no pose for the target", estimate=miss,
                                 **head)
        if not est.usable:
            log.info("invalid estimate of object %d: %s; nothing executed", obj.obj_id, est.problem)
            return AttemptResult(Outcome.INVALID_ESTIMATE, f"invalid estimate: {est.problem}",
                                 estimate=dataclasses.replace(miss, score=float(est.detection.score)), **head)
        T_est = est.T_cam_obj
        ref = self.reference_grasp()
        pads = None if ref is None else ref.pad_points
        estimate = EstimateFacts(len(detections), metrics.PoseErrors.between(T_est, T_cam_gt, obj.points, pads),
                                 float(est.detection.score), T_est.as_matrix())
        start = time.perf_counter()
        obstacles = self.last_obstacles = self.planner.collision_scene(k, frame, detections, truth_scene)
        n_obstacles = None if obstacles is None else int(len(obstacles))
        fixed = self.config.task.grasp_policy == "fixed"
        if fixed and ref is None:  # the fixed policy has no grasp to execute
            idx = R = t = np.zeros(0, int)
        else:
            idx, R, t, _ = self.planner.plan(T_world_cam @ T_est, k, obstacles=obstacles, only=ref.index if fixed else None)
        self.plan_time = time.perf_counter() - start
        before = self._attribution_start(truth_scene or fixed or (loop is not None and loop.closed))
        if len(idx) == 0:
            return AttemptResult(*self._no_grasp(ref), estimate=estimate, plan=PlanFacts(n_obstacle_points=n_obstacles),
                                 scene_model_failure=self._truth_would_lift(k, T_world_cam @ T_est, before), **head)
        T_grasp = Pose(R[0], t[0])
        plan = PlanFacts(int(len(idx)), float(self.prep(obj.obj_id).grasps.width[idx[0]]), T_grasp.as_matrix(),
                         n_obstacles)
        loop = loop or LoopConfig()
        closed = (self._closed_loop(loop, observe, obstacles, T_world_cam @ T_est, T_grasp, int(idx[0]))
                  if loop.closed and observe is not None else None)
        believed = (lambda: closed.trace.T_plan) if closed is not None else (lambda: T_world_cam @ T_est)
        trace, placed = self._execute(T_grasp, loop, closed, on_control_step, believed)
        execution = ExecutionFacts(trace.target_push, trace.closed_on_target,
                                   trace.T_world_grasp_final.as_matrix() if trace.T_world_grasp_final else None,
                                   trace.phase_end_time.get("close"))
        neighbours, detail = (self._neighbour_facts(trace, obj) if self.clutter else (None, trace.detail))
        outcome = Outcome(trace.outcome) if placed is None else placed.outcome
        return AttemptResult(outcome, detail if placed is None else placed.detail, estimate=estimate, plan=plan,
                             scene_model_failure=self._truth_would_lift(k, T_world_cam @ T_est, before)
                             if outcome == Outcome.COLLISION else None,
                             sim_time=trace.sim_time, target_final_height=trace.target_final_height,
                             execution=execution, loop=_loop_facts(closed, estimate.errors, T_world_cam, obj.points, pads),
                             motion=self._motion_facts(), neighbours=neighbours,
                             place=None if placed is None else PlaceFacts.of(self.place_goal, placed, self.config.task.place,
                                                                             self._insert_facts(placed)),
                             **head)

    def _state(self) -> np.ndarray:
        """The simulation's full integration state (``mujoco.mj_getState``): time, positions, velocities,
        actuation, controls, mocap poses, equality activations."""
        import mujoco

        m, d = self.scene.model, self.scene.data
        buf = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION))
        mujoco.mj_getState(m, d, buf, mujoco.mjtState.mjSTATE_INTEGRATION)
        return buf

    def _set_state(self, state: np.ndarray) -> None:
        import mujoco

        m, d = self.scene.model, self.scene.data
        mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(m, d)

    def _attribution_start(self, excluded: bool) -> np.ndarray | None:
        """The state an attempt starts from when its failure can be attributed (a pick in a pile planned
        from what is seen, open loop, the replanning policy), else None (``excluded``, or not a pile pick)."""
        return None if excluded or not self.clutter or self.place_goal is not None else self._state()

    def _truth_would_lift(self, k: int, T_world_est: Pose, before: np.ndarray | None) -> bool | None:
        """Whether a pile's failed attempt is the scene model's (issue 52's failure attribution): the same
        estimate ``T_world_est`` planned among the *true* neighbours and executed open loop from the state
        ``before`` the attempt lifts the target. The state after the attempt is put back, so nothing that
        follows (a clearing run's next attempt) changes. None when not attributable (``before`` None: the
        oracle, a closed loop, the fixed policy, a place)."""
        if before is None:
            return None
        after = self._state()
        try:
            self._set_state(before)
            truth = self.planner.collision_scene(k, None, [], truth=True)
            idx, R, t, _ = self.planner.plan(T_world_est, k, obstacles=truth)
            if len(idx) == 0:
                return False
            trace, _ = self._execute(Pose(R[0], t[0]), LoopConfig(), None, None, lambda: T_world_est)
            return Outcome(trace.outcome) == Outcome.SUCCESS
        finally:
            self._set_state(after)

    def _insert_facts(self, placed: PlaceTrace) -> InsertFacts | None:
        """Whether the placed target rests inside the tray (None: no tray)."""
        if self.tray is None:
            return None
        T = placed.T_world_obj_final
        pts = self.scene.objects[self.target_k].points @ T.R.T + T.t
        cfg = self.config.task.tray
        return InsertFacts(cfg.clearance, self.tray.height, self.tray.inside(pts, cfg.inside_tol))

    def _no_grasp(self, ref: ReferenceGrasp | None) -> tuple[Outcome, str]:
        """The outcome and detail of an attempt with no grasp to execute: ``missed`` when the planner
        found none among the grasp set; the fixed policy's ``grasp_infeasible`` when its one grasp (the
        true pose's, :meth:`reference_grasp`) does not exist or fails a rule at the estimated pose."""
        if self.config.task.grasp_policy == "fixed":
            if ref is None:
                return Outcome.GRASP_INFEASIBLE, "no grasp is feasible at the true pose: the fixed policy has none"
            return Outcome.GRASP_INFEASIBLE, f"the fixed grasp is infeasible at the estimated pose: {self.planner.refusal}"
        if self.clutter:
            return Outcome.MISSED, "no collision-free grasp for the estimated pose among the neighbours (nothing closed)"
        return Outcome.MISSED, "no feasible grasp for the estimated pose (nothing closed)"

    def _execute(self, T_grasp: Pose, loop: LoopConfig, closed: ClosedLoop | None, on_control_step,
                 believed) -> tuple[GraspTrace, PlaceTrace | None]:
        """Run the grasp at ``T_grasp`` (``envs.grasp_execution``): the target's motion started now, the
        hand waiting the first estimate's latency when a loop or a motion makes it matter; with a place
        goal, a successful pick goes on to place (``envs.place_execution``) the object held where
        ``believed()`` (the world pose the executed grasp was planned from) says."""
        scene, k = self.scene, self.target_k
        motion = (MotionDriver(scene.model, scene.data, self.config.motion, self.motion_plan, scene.body_ids[k])
                  if self.motion_plan is not None else None)
        delay = loop.latency if (closed is not None or motion is not None) else 0.0
        args = (scene.model, scene.data, self.handles, scene.body_ids, scene.geom_instance, self.config.execution)
        if self.place_goal is None:
            ex = GraspExecutor(*args, on_control_step=on_control_step)
            return ex.run(k, T_grasp, loop=closed, start_delay=delay, motion=motion), None
        ex = PlaceExecutor(*args, on_control_step=on_control_step)
        ex.static_bodies = (0,) if self.tray is None else (0, tray_body(scene.model))
        return ex.run_place(k, T_grasp, believed, self.place_goal, self.config.task.place, scene.objects[k].points,
                            self.config.scene.table_top_z, loop=closed, start_delay=delay)

    def _motion_facts(self) -> MotionFacts | None:
        """A moving target's direction and push time (None: it stays still)."""
        if self.motion_plan is None:
            return None
        return MotionFacts(float(np.rad2deg(np.arctan2(*self.motion_plan.direction[::-1]))),
                           self.motion_plan.push_time if self.config.motion.kind == "push" else None)

    def _closed_loop(self, loop: LoopConfig, observe, obstacles, T_world_obj_est: Pose, T_grasp: Pose,
                     grasp_index: int) -> ClosedLoop:
        """The closed loop of an attempt (``envs.closed_loop.ClosedLoop``): its re-plans among the same
        obstacles as the first plan."""
        scene, k = self.scene, self.target_k

        ref = self.reference_grasp()
        only = ref.index if self.config.task.grasp_policy == "fixed" and ref is not None else None

        def replan(T_world_obj: Pose):
            idx2, R2, t2, _ = self.planner.plan(T_world_obj, k, obstacles=obstacles, only=only)
            return (int(idx2[0]), Pose(R2[0], t2[0])) if len(idx2) else None

        return ClosedLoop(loop, observe, replan, lambda: scene.T_world_obj(k), T_world_obj_est, T_grasp, grasp_index,
                          0.0)

    def _neighbour_facts(self, trace: GraspTrace, obj) -> tuple[NeighbourFacts, str]:
        """A pile's attempt: what happened to the neighbours and what the gripper hit; and the detail,
        naming what it held instead of the target when it held another object."""
        facts = NeighbourFacts(trace.neighbour_max_push, trace.neighbours_off_table, trace.touched_neighbour,
                               ("neighbour" if trace.touched_neighbour else "target")
                               if trace.outcome == Outcome.COLLISION else None)
        if trace.outcome != Outcome.WRONG_OBJECT:
            return facts, trace.detail
        held = [self.scene.objects[j].name for j in trace.held_instead]
        return facts, f"lifted or held {', '.join(held) or 'another object'} instead of {obj.name}"


def _loop_facts(closed: ClosedLoop | None, errors, T_world_cam: Pose, points: np.ndarray, pads) -> LoopFacts:
    """The loop's estimates, re-plans and switches, the errors of the last pose a grasp was planned
    from (an open loop's: the first estimate's ``errors``) and each applied estimate."""
    if closed is None:
        return LoopFacts(errors)
    from t6d import metrics

    lt = closed.trace
    T_cam_world = T_world_cam.inverse()
    last = metrics.PoseErrors.between(T_cam_world @ lt.T_plan, T_cam_world @ lt.T_plan_true, points, pads)
    applied = [(a.frame_time, a.apply_time,
                None if a.T_world_obj is None else float(np.linalg.norm(a.T_world_obj.t - a.T_world_obj_true.t)))
               for a in lt.applied]
    return LoopFacts(last, lt.n_estimates, lt.n_replans, lt.grasp_switches, applied)


def choose_target(np_random: np.random.Generator, target_obj_ids: list[int],
                  options: dict | None) -> tuple[int, np.random.Generator]:
    """An env's ``reset``: the target (``options["target_obj_id"]``, else drawn uniformly from
    ``target_obj_ids``) and the scene's own generator, both drawn from ``np_random`` in this order."""
    target = (options or {}).get("target_obj_id")
    if target is None:
        target = target_obj_ids[int(np_random.integers(len(target_obj_ids)))]
    return int(target), np.random.default_rng(int(np_random.integers(2**63 - 1)))


def pile_generator(np_random: np.random.Generator) -> np.random.Generator:
    """An env's ``reset`` in clutter: the pile's own generator, drawn from ``np_random`` (the pile,
    its camera and its target are then drawn by :meth:`GraspWorld.build_pile`)."""
    return np.random.default_rng(int(np_random.integers(2**63 - 1)))


__all__ = ["GraspWorld", "WorldConfig", "ObjectPrep", "ReferenceGrasp", "DEFAULT_FORCE_LIMIT", "choose_target",
           "pile_generator"]
