"""The pile scene kind's builder (``WorldConfig.scene_kind == "clutter"``, :mod:`envs.pile`): drop
and settle a pile, draw its target by the target rule, keep its state between the picks of a
clearing run. A mixin of ``envs.world.GraspWorld``: it builds into the world's scene, renderers and
planner (``_compile``, ``renderers``, ``plan``, ``prep``), which the single scene's builder
(``envs.single_scenes``) shares.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from envs.attempt_result import PileFacts, SceneFacts
from envs.errors import EnvConfigError
from envs.obstacles import truth_obstacles
from envs.pile import PileState, flat, touching
from envs.placement import grasps_within_moment
from sim.pose import Pose
from sim.scene import Scene, drop_poses, over_table


class PileScenes:
    """Piles: :meth:`build_pile`, the target rule (:meth:`eligible_targets`), what is left after an
    attempt (:meth:`kept_after_attempt`, :meth:`pile_state_after`)."""

    @property
    def clutter(self) -> bool:
        """Whether this world builds clutter piles (``config.scene_kind == "clutter"``)."""
        return self.config.scene_kind == "clutter"

    def _pile_park(self) -> Pose:
        top = self.config.scene.table_top_z
        return Pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, top + self.config.park_height])

    def _settle_pile(self, rng_look_seed: int, obj_ids: list[int], poses: list[Pose]) -> bool:
        """Compile the pile (the look from ``rng_look_seed``), settle it, and drop the objects that
        fell off the table (the rest rebuilt where they lay and settled again). Sets
        ``self.scene``; returns whether it settled."""
        while True:
            scene = self._compile(np.random.default_rng(rng_look_seed), obj_ids, poses, self._pile_park())
            res = scene.settle()
            self.scene = scene
            geoms = np.flatnonzero(scene.geom_instance >= 0)  # the pile keeps the rolling friction it settled with
            scene.model.geom_friction[geoms, 2] = np.maximum(scene.model.geom_friction[geoms, 2],
                                                             self.config.clutter.rolling_friction)
            fell = set(res.fell_off) if res is not None else set()
            if not fell:
                return bool(res.settled) if res is not None else False
            keep = [k for k, o in enumerate(scene.objects) if o.obj_id not in fell]
            obj_ids = [scene.objects[k].obj_id for k in keep]
            poses = [scene.T_world_obj(k) for k in keep]
            self._fell_off += len(fell)
            if not obj_ids:
                return bool(res.settled)

    def build_pile(self, rng: np.random.Generator, pool, state: PileState | None = None) -> Scene:
        """A settled clutter pile from the objects of ``pool`` (BOP ids), the camera aimed at it
        and the target drawn by the target rule (:mod:`envs.pile`), redrawn until one qualifies
        (``placement.pile.redraws``); or, with ``state``, the pile a clearing run left
        (its objects where they lay, its camera and look; its next target).

        ``placement`` (``envs.attempt_result.SceneFacts``) says whether it settled and holds its
        ``PileFacts``."""
        self.close_scene()
        self.motion_plan = None
        self.place_goal = self.tray = None
        cc = self.config.clutter
        pool = sorted({int(i) for i in pool})
        unknown = [i for i in pool if i not in self.library]
        if unknown or not pool:
            raise EnvConfigError(f"clutter pool {unknown or pool} not in the library; available: {self.library.obj_ids}")
        self._fell_off = 0
        self._pile_scene = True
        if state is not None:
            settled = self._settle_pile(state.look_seed, list(state.obj_ids),
                                        [state.pose(i) for i in range(len(state.obj_ids))])
            self.scene.set_camera(state.camera)
            self._look_seed, redraws = state.look_seed, 0
            ids = [o.obj_id for o in self.scene.objects]
            if state.target not in ids:
                raise EnvConfigError(f"pile state: target {state.target} is not among the objects left {ids}")
            self._make_renderer()
            visib = self._visibility()
            k = ids.index(state.target)
        else:
            self._look_seed = int(rng.integers(2**63 - 1))
            scene_cfg = dataclasses.replace(self.config.scene, drop_half_extent=cc.half_extent)
            lo, hi = cc.n_objects
            for redraws in range(cc.max_redraws + 1):
                n = min(int(rng.integers(lo, hi + 1)), len(pool))
                ids = [int(i) for i in rng.choice(pool, size=n, replace=False)]
                poses = drop_poses([self.library.by_id(i) for i in ids], rng, scene_cfg, pile=True)
                settled = self._settle_pile(self._look_seed, ids, poses)
                if not self.scene.objects:
                    continue
                self.aim_camera(rng)
                self._make_renderer()
                visib = self._visibility()
                eligible = self.eligible_targets(visib)
                if eligible:
                    k = eligible[int(rng.integers(len(eligible)))]
                    break
            else:
                raise EnvConfigError(
                    f"no object of the pool {pool} qualified as a target (>= {cc.min_visib_fract:.0%} visible and "
                    f"a collision-free grasp in its true pose) in {cc.max_redraws + 1} piles")
        self.target_k = k
        scene = self.scene
        target = scene.objects[k]
        prep = self.prep(target.obj_id)
        pile = PileFacts(len(scene.objects), float(visib.get(k, 0.0)),
                         len(touching(scene.data, scene.model, scene.geom_instance, k)), int(redraws), int(self._fell_off))
        self.placement = SceneFacts(-1, prep.grasps is not None, settled, None, pile)
        self._finish_build(rng)
        return scene

    def _visibility(self) -> dict[int, float]:
        """Instance -> BOP ``visib_fract`` in the scene camera (``sim.render``)."""
        frame = self.renderer.render(images=False)
        by_id = {o.obj_id: k for k, o in enumerate(self.scene.objects)}
        return {by_id[g.obj_id]: float(g.visib_fract) for g in frame.objects if g.obj_id in by_id}

    def true_obstacles(self, k: int) -> np.ndarray:
        """The truth's collision scene around instance ``k``: every other object's model points at
        its current true pose [m] (the oracle's)."""
        scene = self.scene
        return truth_obstacles([(o, scene.T_world_obj(j)) for j, o in enumerate(scene.objects) if j != k],
                               self.config.clutter.obstacles)

    def eligible_targets(self, visib: dict[int, float]) -> list[int]:
        """The target rule (:mod:`envs.pile`): instances at least ``min_visib_fract`` visible that
        admit ``min_grasps`` collision-free grasps in their true pose within the centre-of-mass
        moment bound."""
        cc, scene = self.config.clutter, self.scene
        out = []
        for k, obj in enumerate(scene.objects):
            if visib.get(k, 0.0) < cc.min_visib_fract:
                continue
            T = scene.T_world_obj(k)
            idx, _, t, _ = self.planner.plan(T, k, obstacles=self.true_obstacles(k))
            if len(idx) == 0:
                continue
            n = grasps_within_moment(obj, T, self.prep(obj.obj_id).com, t, self.config.placement_config.max_com_moment)
            if n >= cc.min_grasps:
                out.append(k)
        return out

    def kept_after_attempt(self) -> list[int]:
        """The instances still on the table after an attempt: every object lifted (its centre of
        mass ``success_height`` above where it rested) or off the table is taken away."""
        scene, cfg = self.scene, self.config
        p = scene.data.xipos[list(scene.body_ids)]
        lifted = p[:, 2] - self._rest_heights >= cfg.execution.success_height
        on = over_table(p, cfg.scene.table_half_size, cfg.scene.table_top_z)
        return [int(k) for k in np.flatnonzero(np.isfinite(p).all(axis=1) & on & ~lifted)]

    def pile_state_after(self, seed, failures: int) -> PileState:
        """The pile after an attempt, as the next pick of a clearing run starts from it: the
        objects of :meth:`kept_after_attempt` rebuilt where they lay and settled, the next target
        drawn by the target rule from ``numpy.random.default_rng(seed)`` (-1 when none qualifies
        or none is left). Replaces the scene."""
        scene = self.scene
        keep = self.kept_after_attempt()
        ids = [scene.objects[k].obj_id for k in keep]
        poses = [scene.T_world_obj(k) for k in keep]
        camera = scene.T_world_cam
        rng = np.random.default_rng(seed)
        target = -1
        if ids:
            self.close_scene()
            self._fell_off = 0
            self._settle_pile(self._look_seed, ids, poses)
            self.scene.set_camera(camera)
            self._make_renderer()
            eligible = self.eligible_targets(self._visibility())
            ids = [o.obj_id for o in self.scene.objects]
            poses = [self.scene.T_world_obj(k) for k in range(len(ids))]
            if eligible:
                target = ids[eligible[int(rng.integers(len(eligible)))]]
        return PileState(tuple(ids), tuple(flat(T) for T in poses), flat(camera), self._look_seed, target,
                         int(rng.integers(2**63 - 1)), failures)
