"""Training data drawn from the grasp benchmark's own scenes (``t6d generate --mode bench``).

A dataset scene *is* a benchmark episode's scene: :class:`BenchScenes` (the scene source of
``sim.generate.generate``) seeds Gymnasium's
generator exactly as ``YCBGraspTaskEnv.reset(seed=...)`` does, draws the target and the scene
generator with the same :func:`envs.world.choose_target`, and builds the scene with the same
:class:`envs.world.GraspWorld` (target in an admissible stable pose, its distractors, the
parked gripper, the benchmark's viewpoint sampler, image size and intrinsics). Image 0 is the
benchmark's camera for that episode; images 1.. are further viewpoints from the same sampler.
:class:`BenchPileScenes` (``t6d generate --mode bench --scene clutter``) does the same for the
clutter episodes of ``t6d bench --scene clutter``: the pile built as
``YCBGraspTaskEnv.reset(seed=...)`` builds it (:meth:`envs.world.GraspWorld.build_pile`, the
target by the pile's target rule), the camera aimed at the pile's centre in every view.
:class:`BenchWristScenes` (``t6d generate --mode bench --camera wrist``) takes the benchmark's
single scenes through the wrist camera a closed loop sees them with (``t6d bench --loop closed
--camera wrist``): every image is the D405 on the hand somewhere along an open-loop reach
(:func:`envs.grasp_execution.reach_pose`, a time drawn uniformly over the reach) towards the
best grasp planned from the target's pose with an estimate's error (:data:`WRIST_ESTIMATE_ERROR`),
the fingers open and in view, as they are in the loop.

Seed streams. A benchmark episode's seed is below :data:`benchmark.grid.BENCH_SEED_LIMIT`
(2^31; ``t6d bench`` refuses larger ones). Scene ``i`` of a dataset generated with run seed
``s`` uses the episode seed ``DATA_SEED_BASE + s * SCENES_PER_RUN + i`` (2^32 + s 2^24 + i), so
no dataset image is ever a benchmark episode, and runs with different seeds (training vs.
held-out) never share a scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.grid import BENCH_SEED_LIMIT
from envs.errors import EnvConfigError
from envs.grasp_execution import reach_duration, reach_pose
from envs.pile import ClutterConfig
from envs.robots.wrist_camera import WRIST_IMAGES
from envs.world import GraspWorld, choose_target, pile_generator
from envs.world_config import WorldConfig
from sim.camera import Intrinsics
from sim.generate import GenerateConfig
from sim.objects import ObjectLibrary
from sim.pose import Pose
from sim.render import Frame

DATA_SEED_BASE = 2**32
SCENES_PER_RUN = 2**24
MAX_RUN_SEED = 2**20

# The error of the pose a wrist view's reach was planned from (its grasp): per world axis a normal
# of this deviation [m], and a rotation about a uniformly drawn axis by a normal angle of this
# deviation [deg] -- the scale of the network's first estimate in the benchmark (along the ray
# ~20 mm, across it ~8 mm, rotation 10-18 deg; t6d/weights/MODEL_CARD.md), so the hand is where a loop
# driven by such estimates puts it, not only where the oracle's would be.
WRIST_ESTIMATE_ERROR = (0.015, 15.0)
# A top-down approach over the target's origin: the grasp frame's z (approach) pointing down.
_FROM_ABOVE = np.diag([1.0, -1.0, -1.0])

_WORLDS: dict = {}  # per process: one GraspWorld per (library, settings), keeps per-object caches


def dataset_episode_seed(run_seed: int, scene_id: int) -> int:
    """The episode seed of scene ``scene_id`` of a bench-mode dataset with run seed ``run_seed``."""
    if not 0 <= run_seed < MAX_RUN_SEED or not 0 <= scene_id < SCENES_PER_RUN:
        raise EnvConfigError(f"bench-mode data needs 0 <= seed < {MAX_RUN_SEED} and scene ids below "
                             f"{SCENES_PER_RUN}, found seed {run_seed}, scene {scene_id}")
    seed = DATA_SEED_BASE + run_seed * SCENES_PER_RUN + scene_id
    assert seed >= BENCH_SEED_LIMIT
    return seed


def bench_world_config(config: GenerateConfig, pile: bool = False) -> WorldConfig:
    """The benchmark's world settings (its scene, viewpoints, intrinsics, placement), with the
    dataset's shadows and sensor noise: the only fields of ``config`` bench mode reads besides
    ``images_per_scene``, ``seed`` and ``split``; with ``pile``, the clutter episodes' world,
    its piles of ``config.scene.n_objects`` objects (``t6d bench --clutter-objects``)."""
    extra = {}
    if pile:
        extra = {"scene_kind": "clutter", "clutter": ClutterConfig(n_objects=tuple(config.scene.n_objects))}
    return WorldConfig(shadows=config.shadows, depth_noise=config.depth_noise, rgb_noise=config.rgb_noise, **extra)


def _world(library: ObjectLibrary, config: GenerateConfig, pile: bool = False) -> GraspWorld:
    key = (id(library), config.shadows, config.depth_noise, config.rgb_noise, pile,
           tuple(config.scene.n_objects) if pile else None)
    if key not in _WORLDS:
        _WORLDS.clear()
        _WORLDS[key] = GraspWorld(library, bench_world_config(config, pile))
    return _WORLDS[key]


def build_episode_scene(world: GraspWorld, seed: int, target_obj_ids: list[int]):
    """Build the scene of the task env's ``reset(seed=seed)`` (no options: the target is drawn
    from ``target_obj_ids``); returns the scene generator, to draw further viewpoints from."""
    from gymnasium.utils import seeding

    np_random, _ = seeding.np_random(int(seed))
    target, scene_rng = choose_target(np_random, target_obj_ids, None)
    world.build(scene_rng, target)
    return scene_rng


def build_episode_pile(world: GraspWorld, seed: int, pool: list[int]):
    """Build the pile of the clutter task env's ``reset(seed=seed)`` (no options: the pool is
    ``pool``); returns the scene generator, to draw further viewpoints from."""
    from gymnasium.utils import seeding

    np_random, _ = seeding.np_random(int(seed))
    scene_rng = pile_generator(np_random)
    world.build_pile(scene_rng, pool)
    return scene_rng


def wrist_size(intrinsics: Intrinsics) -> str:
    """The ``envs.robots.wrist_camera.WRIST_IMAGES`` key of ``intrinsics`` (a wrist dataset's
    ``GenerateConfig.intrinsics``), or an ``EnvConfigError`` naming the sizes there are."""
    for size, intr in WRIST_IMAGES.items():
        if intr == intrinsics:
            return size
    raise EnvConfigError(f"wrist views are rendered with the wrist camera's intrinsics, one of "
                         f"{sorted(WRIST_IMAGES)}; found {intrinsics}")


def wrist_views(world: GraspWorld, rng: np.random.Generator, n: int, size: str) -> tuple[list[Frame], list[dict]]:
    """``n`` wrist-camera frames (``GraspWorld.render_wrist`` at ``size``) of the world's built
    scene, each from the hand at a time drawn uniformly over an open-loop reach from its parked
    pose towards the best grasp planned from the target's resting pose moved by an error drawn
    from :data:`WRIST_ESTIMATE_ERROR` (no grasp for it: the true pose's, ``GraspWorld.reference_grasp``;
    none either: straight down onto the target's origin), the fingers open; and per frame what it is (reach time [s],
    where its grasp came from, that grasp ``T_world_grasp`` [m], the drawn error [mm, deg]).
    Draws from ``rng`` only. The hand is
    left where the last frame had it: a dataset scene is closed after its frames."""
    from scipy.spatial.transform import Rotation

    h, scene = world.handles, world.scene
    T_park = h.T_world_grasp(scene.data)
    T_true = world.T_world_target_rest
    cfg = world.config.execution
    duration = reach_duration(cfg)
    sigma_t, sigma_deg = WRIST_ESTIMATE_ERROR
    frames, views = [], []
    for _ in range(n):
        dt = rng.normal(0.0, sigma_t, 3)
        axis = rng.normal(size=3)
        angle = np.deg2rad(rng.normal(0.0, sigma_deg))
        R_err = Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix()
        idx, R, t, _ = world.planner.plan(Pose(R_err @ T_true.R, T_true.t + dt), world.target_k)
        if len(idx):
            T_grasp, grasp_from = Pose(R[0], t[0]), "estimate"
        elif (ref := world.reference_grasp()) is not None:
            T_grasp, grasp_from = T_true @ ref.T_obj_grasp, "truth"
        else:
            T_grasp, grasp_from = Pose(_FROM_ABOVE, T_true.t), "above"
        time = float(rng.uniform(0.0, duration))
        h.teleport(scene.model, scene.data, reach_pose(T_park, T_grasp, time, cfg))
        frames.append(world.render_wrist(full_masks=True, size=size))
        views.append({"reach_time": round(time, 4), "grasp_from": grasp_from, "T_world_grasp": T_grasp.as_matrix().tolist(),
                      "estimate_error_mm": round(float(np.linalg.norm(dt)) * 1000.0, 2),
                      "estimate_error_deg": round(abs(float(np.rad2deg(angle))), 2)})
    return frames, views


def render_bench_scene(library: ObjectLibrary, scene_id: int, config: GenerateConfig,
                       obj_ids: tuple[int, ...] = (), pile: bool = False,
                       wrist: bool = False) -> tuple[list[Frame], dict]:
    """The frames of dataset scene ``scene_id`` (image 0 = the benchmark episode's own camera),
    the target drawn from ``obj_ids`` (() = every object), and its ``scene_sim.json`` summary;
    with ``pile``, the clutter episode's pile drawn from ``obj_ids`` (the pool); with ``wrist``,
    the same single scene's :func:`wrist_views` instead, of ``config.intrinsics``' size."""
    ids = list(obj_ids) or library.obj_ids
    unknown = [i for i in ids if i not in library]
    if unknown:
        raise EnvConfigError(f"objects {unknown} not in the library; available: {library.obj_ids}")
    size = wrist_size(config.intrinsics) if wrist else None
    world = _world(library, config, pile)
    seed = dataset_episode_seed(config.seed, scene_id)
    rng = build_episode_pile(world, seed, ids) if pile else build_episode_scene(world, seed, ids)
    try:
        views = None
        if wrist:
            frames, views = wrist_views(world, rng, config.images_per_scene, size)
        else:
            frames = [world.render()]
            for _ in range(config.images_per_scene - 1):
                world.aim_camera(rng)
                frames.append(world.render())
        facts = world.placement
        summary = {"settled": bool(facts.settled), "settle_time": None, "fell_off": [], "unsettled": [],
                   "episode_seed": seed, "target_obj_id": int(world.scene.objects[world.target_k].obj_id),
                   "stable_pose_index": facts.stable_pose_index}
        if pile:
            p = facts.pile
            summary.update(n_objects=p.n_objects, target_visib_fract=p.target_visib_fract, n_touching=p.n_touching,
                           redraws=p.redraws, dropped_off_table=p.fell_off)  # over its draws; not in the scene
        if views is not None:
            summary["wrist_views"] = views
    finally:
        world.close_scene()
    return frames, summary


@dataclass(frozen=True)
class BenchScenes:
    """``sim.generate.SceneSource`` of ``t6d generate --mode bench``: the benchmark's scenes,
    targets drawn from ``obj_ids`` (() = every object of the library)."""

    mode = "bench"
    obj_ids: tuple[int, ...] = ()

    def __call__(self, library: ObjectLibrary, scene_id: int, config: GenerateConfig) -> tuple[list[Frame], dict]:
        return render_bench_scene(library, scene_id, config, self.obj_ids)

    def prepare(self, library: ObjectLibrary, config: GenerateConfig) -> None:
        collision = bench_world_config(config).scene.collision
        for obj in (library.by_id(i) for i in (self.obj_ids or library.obj_ids)):
            obj.collision_parts(collision)


@dataclass(frozen=True)
class BenchPileScenes(BenchScenes):
    """``sim.generate.SceneSource`` of ``t6d generate --mode bench --scene clutter``: the clutter
    benchmark's piles, of ``config.scene.n_objects`` objects drawn from ``obj_ids`` (() = every
    object of the library)."""

    mode = "bench-clutter"

    def __call__(self, library: ObjectLibrary, scene_id: int, config: GenerateConfig) -> tuple[list[Frame], dict]:
        return render_bench_scene(library, scene_id, config, self.obj_ids, pile=True)


@dataclass(frozen=True)
class BenchWristScenes(BenchScenes):
    """``sim.generate.SceneSource`` of ``t6d generate --mode bench --camera wrist``: the
    benchmark's single scenes seen by the wrist camera along reaches (:func:`wrist_views`), at
    the size of ``config.intrinsics`` (a wrist image's: ``envs.robots.wrist_camera.WRIST_IMAGES``)."""

    mode = "bench-wrist"

    def __call__(self, library: ObjectLibrary, scene_id: int, config: GenerateConfig) -> tuple[list[Frame], dict]:
        return render_bench_scene(library, scene_id, config, self.obj_ids, wrist=True)


__all__ = ["DATA_SEED_BASE", "SCENES_PER_RUN", "WRIST_ESTIMATE_ERROR", "BenchPileScenes", "BenchScenes",
           "BenchWristScenes", "bench_world_config", "build_episode_pile", "build_episode_scene",
           "dataset_episode_seed", "render_bench_scene", "wrist_size", "wrist_views"]
