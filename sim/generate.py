"""Synthetic BOP datasets: build, settle and render scenes, and write them atomically.

Scene ``i`` of a run with seed ``s`` draws all its randomness from
``SeedSequence([s, i])``, so a scene is the same whichever worker renders it and whether
the run was resumed. Each scene is written to ``<split>/.tmp_<id>_<pid>/`` and renamed to
``<split>/<id:06d>/`` when complete, so a killed run never leaves a half-written scene and a
rerun skips the finished ones. With worker processes (local or on Ray, :func:`generate`) a
worker renders and encodes the scene and returns its files, and this process writes them the
same way: the files are the same, byte for byte, whoever rendered them. Each scene folder also
holds ``scene_sim.json`` (not BOP): whether it settled, in how long [s], and which obj_ids
never settled or fell off the table.

What a scene is comes from a *scene source* (:class:`SceneSource`): :class:`ClutterScenes`
(1-10 objects dropped and settled, the camera aimed at the clutter, all from
:class:`GenerateConfig`; the default) or one passed to :func:`generate` -- ``t6d generate --mode
bench`` passes ``benchmark.training_scenes.BenchScenes``, the grasp benchmark's own scenes, whose
scene, viewpoints and intrinsics are the benchmark's (``envs.world_config.WorldConfig``), not the
config's.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from collections.abc import Callable
from typing import Protocol
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from sim.bop import SceneWriter, write_camera_json, write_models
from sim.camera import YCBV_INTRINSICS, Intrinsics, ViewpointConfig, sample_viewpoint
from sim.depth_noise import DepthNoiseConfig, add_depth_noise, frame_with_depth
from sim.rgb_noise import RgbNoiseConfig, RgbSensor, frame_with_rgb
from sim.errors import SimError
from sim.objects import ObjectLibrary
from sim.render import Frame, SceneRenderer
from sim.scene import SceneConfig, SettleResult, build_scene

log = logging.getLogger(__name__)

RUN_FILE = "t6d_generate.json"


@dataclass(frozen=True)
class GenerateConfig:
    """What a generation run renders. ``shadows``: shadow-casting lights (realism, ~5x slower).

    ``images_per_scene``, ``seed``, ``split``, ``shadows``, ``depth_noise`` (sensor noise on
    the written depth, :mod:`sim.depth_noise`; None = exact) and ``rgb_noise`` (on the written
    RGB, :mod:`sim.rgb_noise`; None = exact) hold for every scene source;
    ``intrinsics``, ``scene`` and ``viewpoint`` are :class:`ClutterScenes`' (another source,
    such as the benchmark's scenes, has its own).
    """

    images_per_scene: int = 10
    seed: int = 0
    split: str = "train_synt"
    shadows: bool = True
    intrinsics: Intrinsics = YCBV_INTRINSICS
    scene: SceneConfig = field(default_factory=SceneConfig)
    viewpoint: ViewpointConfig = field(default_factory=ViewpointConfig)
    depth_noise: DepthNoiseConfig | None = None
    rgb_noise: RgbNoiseConfig | None = None


def scene_rng(seed: int, scene_id: int) -> np.random.Generator:
    """The random generator of scene ``scene_id`` in a run seeded ``seed``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(scene_id)]))


def render_scene(library: ObjectLibrary, scene_id: int, config: GenerateConfig) -> tuple[list[Frame], dict]:
    """Build, settle and render clutter scene ``scene_id`` from ``config.images_per_scene``
    viewpoints; the frames and the settling summary (:func:`settle_summary`)."""
    rng = scene_rng(config.seed, scene_id)
    scene = build_scene(library, rng, config.scene, intrinsics=config.intrinsics)
    settle = scene.settle()
    frames = []
    sensor = None if config.rgb_noise is None else RgbSensor(config.rgb_noise, rng.spawn(1)[0])  # rng not advanced
    with SceneRenderer(scene, shadows=config.shadows) as renderer:
        for _ in range(config.images_per_scene):
            scene.set_camera(sample_viewpoint(rng, scene.clutter_centre(), config.viewpoint))
            frame = renderer.render()
            frames.append(frame if sensor is None else frame_with_rgb(frame, sensor(frame.rgb)))
    if config.depth_noise is not None:
        noise_rng = np.random.default_rng(int(rng.integers(2**63 - 1)))  # after every scene draw
        frames = [frame_with_depth(f, add_depth_noise(f.depth, noise_rng, config.depth_noise)) for f in frames]
    return frames, settle_summary(settle)


def settle_summary(settle: SettleResult | None) -> dict:
    """How the physics went (``scene_sim.json``): settled, time [s], obj_ids unsettled / fallen."""
    if settle is None:
        return {"settled": False, "settle_time": 0.0, "fell_off": [], "unsettled": []}
    return {"settled": bool(settle.settled), "settle_time": settle.time, "fell_off": list(settle.fell_off),
            "unsettled": list(settle.unsettled)}


class SceneSource(Protocol):
    """What a dataset's scenes are: ``source(library, scene_id, config) -> (frames, summary)``
    (the summary becomes ``scene_sim.json``), ``prepare(library, config)`` (once per run, before
    the workers start: decompose the objects' collision geometry, cached on disk), and the
    ``mode`` and ``obj_ids`` recorded in the run file. Picklable: workers are spawned."""

    mode: str
    obj_ids: tuple[int, ...]

    def __call__(self, library: ObjectLibrary, scene_id: int, config: GenerateConfig) -> tuple[list[Frame], dict]:
        ...

    def prepare(self, library: ObjectLibrary, config: GenerateConfig) -> None:
        ...


@dataclass(frozen=True)
class ClutterScenes:
    """Clutter scenes (:func:`render_scene`): every object of the library may be dropped."""

    mode = "clutter"
    obj_ids: tuple[int, ...] = ()

    def __call__(self, library: ObjectLibrary, scene_id: int, config: GenerateConfig) -> tuple[list[Frame], dict]:
        return render_scene(library, scene_id, config)

    def prepare(self, library: ObjectLibrary, config: GenerateConfig) -> None:
        for obj in (library.by_id(i) for i in (self.obj_ids or library.obj_ids)):
            obj.collision_parts(config.scene.collision)


def write_scene(library: ObjectLibrary, split_dir: Path, scene_id: int, config: GenerateConfig,
                source: SceneSource = ClutterScenes()) -> dict:
    """Render scene ``scene_id`` into ``split_dir/<scene_id:06d>`` atomically; returns a summary."""
    final = Path(split_dir) / f"{scene_id:06d}"
    tmp = Path(split_dir) / f".tmp_{scene_id:06d}_{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    frames, sim_summary = source(library, scene_id, config)
    writer = SceneWriter(tmp)
    for im_id, frame in enumerate(frames):
        writer.add(im_id, frame)
    writer.close()
    summary = {"scene_id": scene_id, "images": len(frames), **sim_summary}
    # Not part of BOP (readers ignore it): how the physics went, per scene.
    (tmp / "scene_sim.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    os.replace(tmp, final)  # atomic on one file system; `final` must not exist
    return summary


def _run_record(config: GenerateConfig, library: ObjectLibrary, source: SceneSource) -> dict:
    settings = {**asdict(config), "mode": source.mode, "obj_ids": list(source.obj_ids)}
    return {"config": json.loads(json.dumps(settings, default=list)), "library": library.source,
            "obj_ids": library.obj_ids}


def prepare_output(out: Path, library: ObjectLibrary, config: GenerateConfig,
                   source: SceneSource = ClutterScenes()) -> tuple[Path, set[int]]:
    """Create ``out`` (camera.json, models/, run record), drop stale temporary scene folders,
    and return the split folder and the ids of scenes already complete.

    Raises SimError when ``out`` holds a run with different settings (resuming it would mix them).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    record = _run_record(config, library, source)
    run_file = out / RUN_FILE
    if run_file.is_file():
        with open(run_file, encoding="utf-8") as f:
            previous = json.load(f)
        if previous != record:
            raise SimError(f"{run_file}: {out} was generated with other settings; use a new --out "
                           f"or the same settings to resume (previous: {previous['config']})")
    else:
        write_camera_json(out, config.intrinsics)
        write_models(out / "models", library)
        tmp = run_file.with_suffix(".tmp")
        tmp.write_text(json.dumps(record, indent=1), encoding="utf-8")
        os.replace(tmp, run_file)
    split_dir = out / config.split
    split_dir.mkdir(exist_ok=True)
    for stale in split_dir.glob(".tmp_*"):
        shutil.rmtree(stale, ignore_errors=True)
    done = {int(p.name) for p in split_dir.iterdir() if p.is_dir() and p.name.isdigit()}
    return split_dir, done


# -- worker processes ----------------------------------------------------------------------
_WORKER: dict = {}


def _init_worker(models_dir: str | None, config: GenerateConfig, source: SceneSource) -> None:
    """Per-process setup of a worker (local or Ray): the library, the config and the scene source,
    kept for every scene it renders."""
    logging.basicConfig(level=logging.WARNING)
    _WORKER["library"] = ObjectLibrary.load(models_dir) if models_dir else ObjectLibrary.standins()
    _WORKER["config"] = config
    _WORKER["source"] = source


def scene_files(library: ObjectLibrary, scene_id: int, config: GenerateConfig,
                source: SceneSource = ClutterScenes()) -> tuple[int, dict[str, bytes], dict]:
    """Scene ``scene_id`` as :func:`write_scene` writes it, in memory: ``(scene_id, files, summary)``
    with ``files`` relative path (``rgb/000000.png``, ``scene_gt.json``, ...) -> bytes. Written
    by :func:`write_scene` into a private temporary folder, so the bytes are the local
    generator's; a worker on another machine needs no access to the output folder."""
    with tempfile.TemporaryDirectory(prefix="t6d_scene_") as tmp:
        summary = write_scene(library, Path(tmp), scene_id, config, source)
        root = Path(tmp) / f"{scene_id:06d}"
        files = {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
    return scene_id, files, summary


def place_scene(split_dir: Path, scene_id: int, files: dict[str, bytes]) -> None:
    """Write the ``files`` of :func:`scene_files` to ``split_dir/<scene_id:06d>`` atomically (a
    temporary folder renamed when complete, as :func:`write_scene` does)."""
    final = Path(split_dir) / f"{scene_id:06d}"
    tmp = Path(split_dir) / f".tmp_{scene_id:06d}_{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    for rel, data in files.items():
        path = tmp / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    os.replace(tmp, final)  # atomic on one file system; `final` must not exist


def _work(scene_id: int) -> tuple[int, dict[str, bytes], dict]:
    """A worker's task: :func:`scene_files` of ``scene_id`` with the worker's setup."""
    return scene_files(_WORKER["library"], scene_id, _WORKER["config"], _WORKER["source"])


def generate(out: Path, models_dir: str | None, n_scenes: int, config: GenerateConfig, workers: int = 1,
             on_scene: Callable[[dict], None] | None = None, source: SceneSource = ClutterScenes(),
             backend: str = "local", ray_address: str | None = None) -> list[dict]:
    """Write scenes ``0 .. n_scenes - 1`` of a dataset into ``out``, skipping complete ones.

    Args:
        models_dir: object models folder (``ObjectLibrary.load``); None for the stand-ins.
        workers: processes, each rendering whole scenes (1 = in this process); with
            ``backend="ray"`` and no ``ray_address``, the CPUs of a new local Ray instance.
        on_scene: called with each finished scene's summary (progress bars).
        source: what the scenes are (:class:`SceneSource`; picklable: workers are spawned).
        backend: ``local`` (spawned processes) or ``ray`` (``sim.ray_pool.RayPool``, each scene a
            task). Workers render and encode a scene (:func:`scene_files`) and return its files;
            this process writes them (:func:`place_scene`), so the output is the same, byte for
            byte, whichever backend and however many workers.
        ray_address: the Ray cluster to join (None: a new local instance on 127.0.0.1).
    Returns:
        Summaries of the scenes written by this call.
    """
    if n_scenes < 0 or workers < 1 or config.images_per_scene < 1:
        raise SimError(f"need scenes >= 0, workers >= 1, images per scene >= 1; found "
                       f"{n_scenes}, {workers}, {config.images_per_scene}")
    if backend not in ("local", "ray"):
        raise SimError(f"backend must be 'local' or 'ray', found {backend!r}")
    library = ObjectLibrary.load(models_dir) if models_dir else ObjectLibrary.standins()
    split_dir, done = prepare_output(Path(out), library, config, source)
    todo = [i for i in range(n_scenes) if i not in done]
    source.prepare(library, config)  # once here, not in every worker (cached on disk)
    summaries = []
    if backend == "local" and (workers == 1 or len(todo) <= 1):
        for scene_id in todo:
            summaries.append(write_scene(library, split_dir, scene_id, config, source))
            if on_scene:
                on_scene(summaries[-1])
        return summaries
    if not todo:
        return summaries
    # The models folder as this process sees it: a worker's working directory may be another (Ray).
    initargs = (str(Path(models_dir).expanduser().absolute()) if models_dir else None, config, source)
    if backend == "ray":
        from sim.ray_pool import RayPool

        pool = RayPool(_init_worker, initargs, address=ray_address, workers=workers, label=lambda i: f"scene {i}")
    else:
        import multiprocessing as mp

        # spawn, not fork: each worker makes its own OpenGL context from a clean process.
        pool = mp.get_context("spawn").Pool(workers, initializer=_init_worker, initargs=initargs)
    with pool:
        for scene_id, files, summary in pool.imap_unordered(_work, todo):
            place_scene(split_dir, scene_id, files)
            summaries.append(summary)
            if on_scene:
                on_scene(summary)
    return summaries
