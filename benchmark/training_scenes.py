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

Seed streams. A benchmark episode's seed is below :data:`benchmark.grid.BENCH_SEED_LIMIT`
(2^31; ``t6d bench`` refuses larger ones). Scene ``i`` of a dataset generated with run seed
``s`` uses the episode seed ``DATA_SEED_BASE + s * SCENES_PER_RUN + i`` (2^32 + s 2^24 + i), so
no dataset image is ever a benchmark episode, and runs with different seeds (training vs.
held-out) never share a scene.
"""

from __future__ import annotations

from dataclasses import dataclass

from benchmark.grid import BENCH_SEED_LIMIT
from envs.errors import EnvConfigError
from envs.pile import ClutterConfig
from envs.world import GraspWorld, WorldConfig, choose_target, pile_generator
from sim.generate import GenerateConfig
from sim.objects import ObjectLibrary
from sim.render import Frame

DATA_SEED_BASE = 2**32
SCENES_PER_RUN = 2**24
MAX_RUN_SEED = 2**20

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
        extra = {"placement": "clutter", "clutter": ClutterConfig(n_objects=tuple(config.scene.n_objects))}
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


def render_bench_scene(library: ObjectLibrary, scene_id: int, config: GenerateConfig,
                       obj_ids: tuple[int, ...] = (), pile: bool = False) -> tuple[list[Frame], dict]:
    """The frames of dataset scene ``scene_id`` (image 0 = the benchmark episode's own camera),
    the target drawn from ``obj_ids`` (() = every object), and its ``scene_sim.json`` summary;
    with ``pile``, the clutter episode's pile drawn from ``obj_ids`` (the pool)."""
    ids = list(obj_ids) or library.obj_ids
    unknown = [i for i in ids if i not in library]
    if unknown:
        raise EnvConfigError(f"objects {unknown} not in the library; available: {library.obj_ids}")
    world = _world(library, config, pile)
    seed = dataset_episode_seed(config.seed, scene_id)
    rng = build_episode_pile(world, seed, ids) if pile else build_episode_scene(world, seed, ids)
    try:
        frames = [world.render()]
        for _ in range(config.images_per_scene - 1):
            world.aim_camera(rng)
            frames.append(world.render())
        info = world.placement_info
        summary = {"settled": bool(info.get("settled")), "settle_time": None, "fell_off": [], "unsettled": [],
                   "episode_seed": seed, "target_obj_id": int(world.scene.objects[world.target_k].obj_id),
                   "stable_pose_index": info.get("stable_pose_index")}
        if pile:
            summary.update({k: info[k] for k in ("n_objects", "target_visib_fract", "n_touching", "redraws")},
                           dropped_off_table=int(info["fell_off"]))  # over its draws; not in the scene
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


__all__ = ["DATA_SEED_BASE", "SCENES_PER_RUN", "BenchPileScenes", "BenchScenes", "bench_world_config",
           "build_episode_pile", "build_episode_scene", "dataset_episode_seed", "render_bench_scene"]
