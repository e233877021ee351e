"""Scene rendering and dataset generation throughput (not a test).

Prints images/s, all measured in this run on the same settled 10-object scene:
- this code (``SceneRenderer.render``: RGB + depth + instance masks + ground truth, with and
  without the per-object full-silhouette renders) vs. a bare ``mujoco.Renderer`` loop doing
  RGB + depth + segmentation on the same model; the ratio is the harness overhead;
- each with shadow-casting lights on and off;
- ``t6d generate`` images/s with 1 and with 2 worker processes.

    MUJOCO_GL=egl python perf/render.py [--frames 20] [--scenes 4] [--images-per-scene 5]

Objects come from ``$T6D_MODELS_DIR`` (the stand-ins when unset). Shared CPUs make the
absolute numbers noisy; the ratios within one run are the point.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from sim.camera import sample_viewpoint  # noqa: E402
from sim.objects import ObjectLibrary  # noqa: E402
from sim.render import SceneRenderer  # noqa: E402
from sim.scene import CAMERA_NAME, SceneConfig, build_scene  # noqa: E402


def bare_loop(scene, frames: int, shadows: bool) -> float:
    """images/s of update_scene + RGB + depth + segmentation with a plain mujoco.Renderer."""
    intr = scene.intrinsics
    with mujoco.Renderer(scene.model, height=intr.height, width=intr.width) as r:
        def one():
            r.update_scene(scene.data, camera=CAMERA_NAME)
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
            r.render()
            r.enable_depth_rendering()
            r.render()
            r.disable_depth_rendering()
            r.enable_segmentation_rendering()
            r.render()
            r.disable_segmentation_rendering()

        one()  # warm-up
        start = time.perf_counter()
        for _ in range(frames):
            one()
        return frames / (time.perf_counter() - start)


def harness_loop(scene, frames: int, shadows: bool, full_masks: bool) -> float:
    with SceneRenderer(scene, shadows=shadows, full_masks=full_masks) as renderer:
        renderer.render()  # warm-up
        start = time.perf_counter()
        for _ in range(frames):
            renderer.render()
        return frames / (time.perf_counter() - start)


def generate_rate(workers: int, scenes: int, images: int, shadows: bool) -> float:
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "cli.main", "generate", "--out", out, "--scenes", str(scenes),
               "--images-per-scene", str(images), "--workers", str(workers)]
        if not shadows:
            cmd.append("--no-shadows")
        start = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return scenes * images / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20, help="timed renders per configuration")
    parser.add_argument("--scenes", type=int, default=4, help="scenes per t6d generate run")
    parser.add_argument("--images-per-scene", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skip-generate", action="store_true")
    args = parser.parse_args()

    library = ObjectLibrary.from_env()
    rng = np.random.default_rng(args.seed)
    scene = build_scene(library, rng, SceneConfig(n_objects=(10, 10)))
    scene.settle()
    scene.set_camera(sample_viewpoint(rng, scene.clutter_centre()))
    intr = scene.intrinsics
    print(f"objects: {library.source}; {len(scene.objects)} in the scene; {intr.width}x{intr.height}; "
          f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}")
    print(f"{'shadows':8s} {'bare RGB+D+seg':>15s} {'harness':>9s} {'ratio':>6s} {'harness, no full masks':>23s} {'ratio':>6s}")
    for shadows in (False, True):
        bare = bare_loop(scene, args.frames, shadows)
        full = harness_loop(scene, args.frames, shadows, full_masks=True)
        lean = harness_loop(scene, args.frames, shadows, full_masks=False)
        print(f"{'on' if shadows else 'off':8s} {bare:11.1f} i/s {full:5.1f} i/s {full / bare:6.2f} "
              f"{lean:19.1f} i/s {lean / bare:6.2f}")
    if args.skip_generate:
        return
    print(f"t6d generate, {args.scenes} scenes x {args.images_per_scene} images (incl. start-up, "
          "model loading, settling, PNG writing):")
    for shadows in (False, True):
        one = generate_rate(1, args.scenes, args.images_per_scene, shadows)
        two = generate_rate(2, args.scenes, args.images_per_scene, shadows)
        print(f"  shadows {'on ' if shadows else 'off'}: 1 worker {one:.2f} i/s, 2 workers {two:.2f} i/s "
              f"(x{two / one:.2f})")


if __name__ == "__main__":
    main()
