"""The single scene kind's builder (``WorldConfig.scene_kind == "single"``): the target in one of
its stable resting poses that admit a grasp of the gripper (``envs.placement``), distractors dropped around
it, a belt under it when it slides (``envs.motion``). A mixin of ``envs.world.GraspWorld``, as the
pile's builder (``envs.pile_scenes``) is.
"""

from __future__ import annotations

import numpy as np

from envs.attempt_result import SceneFacts
from envs.errors import EnvConfigError
from envs.motion import BELT_THICKNESS, draw_motion, motion_rng
from envs.place_goal import PlaceGoal, draw_place_goal, footprint_radius, model_centre, place_rng
from envs.placement import sample_placement
from envs.tray import Tray, footprint, place_tray, wall_height
from sim.pose import Pose
from sim.scene import Scene, drop_poses


class SingleScenes:
    """One target at rest: :meth:`build`."""

    def build(self, rng: np.random.Generator, target_obj_id: int, distractor_pool=None) -> Scene:
        """A settled scene with the target (and distractors), the camera aimed at the target
        (``scene_kind="single"``; a clutter pile is :meth:`build_pile`)."""
        self.close_scene()
        cfg = self.config
        if cfg.scene_kind == "clutter":
            raise EnvConfigError("a clutter world builds piles (GraspWorld.build_pile): its target is drawn by the "
                                 "pile's target rule, not given")
        top = cfg.scene.table_top_z
        pool = [i for i in (distractor_pool or self.library.obj_ids) if i != target_obj_id]
        lo, hi = cfg.n_distractors
        n_d = min(int(rng.integers(lo, hi + 1)), len(pool))
        others = [int(i) for i in rng.choice(pool, size=n_d, replace=False)] if n_d else []
        obj_ids = [target_obj_id] + others
        objects = [self.library.by_id(i) for i in obj_ids]
        prep = self.prep(target_obj_id)
        motion = cfg.motion
        # the direction from a generator of its own, keyed off rng's seed without drawing from rng or
        # spawning a child of it (the scene's look spawns one): the scene, its look and the
        # direction are the same at every speed, and the scene is the still target's but the belt
        self.motion_plan = draw_motion(motion_rng(rng), motion) if motion.moves else None
        if motion.on_belt:
            top = top + BELT_THICKNESS  # the target rests on the belt
        T_target, pose_index = sample_placement(prep.poses, rng, top, config=cfg.placement_config)
        poses = [T_target] + self._distractor_poses(objects[1:], rng, T_target.t)
        park = Pose(np.diag([1.0, -1.0, -1.0]), [poses[0].t[0], poses[0].t[1], cfg.scene.table_top_z + cfg.park_height])
        belt = (T_target.t[:2], self.motion_plan.direction) if motion.on_belt else None
        tray = cfg.task.tray
        self._tray_plane = prep.poses[pose_index].T_plane_obj
        half_inner = None if tray is None else footprint(objects[0].points, self._tray_plane)[1] + tray.clearance
        scene = self._compile(rng, obj_ids, poses, park, belt=belt, tray=half_inner)
        res = scene.settle()
        self.placement = SceneFacts(pose_index, bool(prep.admits_grasp), bool(res.settled) if res is not None else False,
                                    prep.poses[pose_index].probability)
        self.scene, self.target_k, self._pile_scene = scene, 0, False
        self.aim_camera(rng)
        self._finish_build(rng)
        self.place_goal = self._place_goal(rng) if cfg.task.place is not None else None
        self.tray = None if tray is None else self._place_tray(half_inner)
        return scene

    def _place_tray(self, half_inner: np.ndarray) -> Tray:
        """The tray around the place goal, its walls as high as the goal's grasp allows (``envs.tray``):
        the grasp planned from the true pose, at the goal (none: the highest walls)."""
        cfg, scene, goal = self.config, self.scene, self.place_goal
        ref = self.reference_grasp()
        top = cfg.scene.table_top_z
        height = (cfg.task.tray.max_wall_height if ref is None else
                  wall_height(goal.T_world_obj @ ref.T_obj_grasp, ref.width, top, cfg.task.tray, self.hand))
        return place_tray(scene.model, scene.data, goal.T_world_obj, self._tray_plane, scene.objects[0].points,
                          half_inner, height, top)

    def _place_goal(self, rng: np.random.Generator) -> PlaceGoal:
        """The settled target's place goal (``envs.place_goal``), from a generator of its own keyed off
        ``rng``'s seed: the scene is the pick's, the goal a function of the seed and the truth."""
        cfg, scene = self.config, self.scene
        distractors = []
        for k in range(1, len(scene.objects)):
            T = scene.T_world_obj(k)
            pts = scene.objects[k].points @ T.R.T + T.t
            c = model_centre(pts)
            distractors.append((c[:2], footprint_radius(pts, c[:2])))
        return draw_place_goal(place_rng(rng), self.T_world_target_rest, scene.objects[0], cfg.task.place,
                               cfg.scene.table_half_size, cfg.panda.base, distractors)

    def _distractor_poses(self, objects, rng, target_pos) -> list[Pose]:
        """Random drop poses for the distractors, pushed out of a disc around the target."""
        cfg = self.config
        poses = drop_poses(objects, rng, cfg.scene) if objects else []
        out = []
        for obj, T in zip(objects, poses):
            d = T.t[:2] - target_pos[:2]
            r = np.linalg.norm(d)
            need = cfg.distractor_clearance + obj.bounding_sphere[1]
            if r < need:
                d = d / r if r > 1e-6 else np.array([1.0, 0.0])
                T = Pose(T.R, np.array([*(target_pos[:2] + need * d), T.t[2]]))
            out.append(T)
        return out
