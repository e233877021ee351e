"""Grasp planning in one scene: which grasps of an object's set are feasible at a pose, clear of the
obstacles and reachable by the robot, the grasp planned from the truth (the reference), and the
collision scene an attempt plans among.

A :class:`GraspPlanner` is made by the world for each scene it builds (``GraspWorld.planner``) and
lives as long as that scene: its reference grasps are the scene's. World frame z up, metres;
grasps are the pinch frame of ``envs.grasp_sets`` (origin between the pads, x = closing axis,
z = approach axis). The robot's own reach rule is its handle's (``GripperHandles.reachable_grasps``:
every grasp for the floating hand, the Panda's inverse kinematics), so no robot is named here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from envs.grasp_sets import rank_grasps
from envs.object_prep import ObjectPrep
from envs.obstacles import gripper_collides, observed_obstacles
from envs.robots.gripper import GripperHandles
from envs.world_config import WorldConfig
from sim.objects import ObjectLibrary
from sim.pose import Pose
from sim.scene import Scene
from t6d.detection import Detection, target_estimate


@dataclass(frozen=True)
class ReferenceGrasp:
    """A grasp in the target's object frame: ``T_obj_grasp`` (the pinch frame) [m], the jaw
    ``width`` [m] at which the pads meet the object, and its ``index`` in the object's grasp set."""

    T_obj_grasp: Pose
    width: float
    index: int = -1  # its index in the object's grasp set (the fixed policy executes that grasp)

    @property
    def pad_points(self) -> np.ndarray:
        """(2, 3) centres of the two pads' contact faces in the object frame [m]: the pinch
        origin -+ width / 2 along the closing axis."""
        x = self.T_obj_grasp.R[:, 0]
        return self.T_obj_grasp.t + np.outer([-0.5, 0.5], x) * self.width


class GraspPlanner:
    """The grasps of ``scene``'s objects for the robot of ``handles``.

    Args:
        scene: the compiled scene (objects, MuJoCo data, camera).
        handles: the robot's handles (its reach rule).
        config: the world's config (ranking, approach start, reach checks, obstacles' margin).
        prep: an object's grasp set, centre of mass and stable poses by BOP id (``GraspWorld.prep``).
        library: the objects' models (the detections' model points for the collision scene).
        clutter: the scene is a pile (``config.clutter.rank``: any approach from above the table).
        support_z: [m] height of the surface the objects rest on (the table, or a belt's top).
        true_obstacles: instance -> (N, 3) world points [m] of every other object's true model
            (a pile's; read for the reference grasp and the oracle's collision scene only).
    """

    def __init__(self, scene: Scene, handles: GripperHandles, config: WorldConfig,
                 prep: Callable[[int], ObjectPrep], library: ObjectLibrary, *, clutter: bool, support_z: float,
                 true_obstacles: Callable[[int], np.ndarray]) -> None:
        self.scene, self.handles, self.config = scene, handles, config
        self._prep, self.library = prep, library
        self.clutter, self.support_z = clutter, support_z
        self._true_obstacles = true_obstacles
        self._reference: dict[int, ReferenceGrasp | None] = {}
        self.refusal = ""  # why the last plan found no grasp ("" when it found one)

    def plan(self, T_world_obj_est: Pose, k: int, obstacles: np.ndarray | None = None, only: int | None = None):
        """Feasible grasps of instance ``k`` for the estimated pose, best first:
        ``envs.grasp_sets.rank_grasps`` (the table and the approach direction), then, given
        ``obstacles`` ((N, 3) world points [m], ``envs.obstacles``), only the grasps whose gripper
        clears them at the grasp and along the approach; then those the robot reaches (the Panda's
        first ``panda.reachable_kept`` of the ``panda.max_reach_checks`` best, grasp and approach start).
        ``only``: the one grasp of the set to consider (the fixed policy's), by the same rules.
        Returns (indices into the grasp set, R_world_grasp, t_world_grasp [m], score); when none is
        left, :attr:`refusal` says which rule removed the last."""
        cfg = self.config
        prep = self._prep(self.scene.objects[k].obj_id)
        self.refusal = ""
        if prep.grasps is None:
            self.refusal = "the object has no grasp set"
            return np.zeros(0, int), np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros(0)
        rank = cfg.clutter.rank if self.clutter else cfg.rank
        idx, R, t, score = rank_grasps(prep.grasps, T_world_obj_est, prep.com, self.support_z, rank)
        if only is not None:
            sel = idx == only
            idx, R, t, score = idx[sel], R[sel], t[sel], score[sel]
        if not len(idx):
            self.refusal = "it would approach from below or reach into the table"
        if obstacles is not None and len(obstacles) and len(idx):
            free = ~gripper_collides(obstacles, R, t, prep.grasps.width[idx], cfg.execution.approach_start,
                                     cfg.clutter.obstacles.margin, hand=prep.grasps.hand)
            idx, R, t, score = idx[free], R[free], t[free], score[free]
            self.refusal = "" if len(idx) else "the gripper would hit the neighbours"
        keep = self.handles.reachable_grasps(self.scene.data, R, t, cfg.execution.approach_start,
                                             cfg.panda.max_reach_checks, cfg.panda.reachable_kept)
        if len(keep) < len(idx):  # a robot arm that cannot reach them all (the hand's own rule)
            idx, R, t, score = idx[keep], R[keep], t[keep], score[keep]
            self.refusal = "" if len(idx) else "the robot cannot reach it"
        return idx, R, t, score

    def reference_grasp(self, k: int, T_world_obj_rest: Pose) -> ReferenceGrasp | None:
        """The grasp planned from instance ``k``'s *true* resting pose ``T_world_obj_rest`` -- the
        one the oracle executes, among the true neighbours in a pile -- in its object frame, or None
        when no grasp is feasible there (or the object has no grasp set). Computed once per
        instance of the scene."""
        if k not in self._reference:
            obstacles = self._true_obstacles(k) if self.clutter else None
            idx, R, t, _ = self.plan(T_world_obj_rest, k, obstacles=obstacles)
            width = float(self._prep(self.scene.objects[k].obj_id).grasps.width[idx[0]]) if len(idx) else 0.0
            self._reference[k] = (ReferenceGrasp(T_world_obj_rest.inverse() @ Pose(R[0], t[0]), width, int(idx[0]))
                                  if len(idx) else None)
        return self._reference[k]

    def collision_scene(self, k: int, frame, detections: list[Detection], truth: bool) -> np.ndarray | None:
        """The obstacles a grasp of instance ``k`` is planned among (``envs.obstacles``; None outside
        a pile): with ``truth`` (the oracle) every other object's true model points, else the points
        made from ``frame`` (its depth image, camera pose and intrinsics) and the ``detections``
        alone (``config.clutter.obstacles``)."""
        if not self.clutter:
            return None
        if truth:
            return self._true_obstacles(k)
        est = target_estimate(detections, self.scene.objects[k].obj_id)
        return observed_obstacles(None if frame is None else frame.depth, self.scene.intrinsics.K,
                                  self.scene.T_world_cam, detections, est.detection if est.usable else None,
                                  self.library, self.config.scene.table_top_z, self.config.clutter.obstacles)
