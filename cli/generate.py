"""``t6d generate``: write a synthetic BOP dataset of settled YCB scenes (resumable)."""

from __future__ import annotations

import argparse
import os

from cli.args import non_negative_int, positive_int, rgb_noise_choice, writable_folder


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output dataset folder (created; reruns resume it)")
    parser.add_argument("--scenes", type=non_negative_int, default=10, help="number of scenes")
    parser.add_argument("--images-per-scene", type=positive_int, default=10, help="camera viewpoints per scene")
    parser.add_argument("--workers", type=positive_int, default=1, help="processes, each rendering its own scenes")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="run seed; scene i uses SeedSequence([seed, i])")
    parser.add_argument("--split", default="train_synt", help="BOP split folder name")
    parser.add_argument("--models-dir", default=None,
                        help="object models folder (default: $T6D_MODELS_DIR; unset: primitive stand-ins)")
    parser.add_argument("--min-objects", type=positive_int, default=None,
                        help="clutter mode: fewest objects per scene (default 1); bench mode with --scene clutter: per "
                             "pile (default 4, as t6d bench --clutter-objects)")
    parser.add_argument("--max-objects", type=positive_int, default=None,
                        help="clutter mode: most objects per scene (default 10); bench mode with --scene clutter: per "
                             "pile (default 8)")
    parser.add_argument("--no-shadows", action="store_true", help="no shadow-casting lights (faster)")
    parser.add_argument("--mode", choices=["clutter", "bench"], default="clutter",
                        help="clutter: 1-10 objects dropped and settled; bench: the grasp benchmark's own scenes "
                             "(benchmark.training_scenes: the target in a stable pose, the parked gripper, the benchmark's "
                             "viewpoints), on seeds no benchmark episode uses")
    parser.add_argument("--scene", choices=["single", "clutter"], default="single",
                        help="bench mode: single (default), the target alone on the table; clutter, the piles of "
                             "t6d bench --scene clutter (its target rule, the camera aimed at the pile), drawn from "
                             "--objects")
    parser.add_argument("--camera", choices=["scene", "wrist"], default="scene",
                        help="bench mode: the benchmark's scene camera (default), or the RealSense D405 on the hand "
                             "along reaches towards grasps planned from poses with an estimate's error, as t6d bench "
                             "--loop closed --camera wrist sees the scene (benchmark.training_scenes.BenchWristScenes; "
                             "single scenes only; --depth-noise then gives the D405's noise, as the loop's)")
    parser.add_argument("--wrist-image", choices=["320x240", "640x480"], default=None,
                        help="--camera wrist: the D405's image, 320x240 (default, as t6d bench --camera wrist) or "
                             "640x480, the size of the scene camera's images, to train beside them in one folder")
    parser.add_argument("--objects", default="all",
                        help="bench mode: the targets, comma-separated BOP ids or names, or 'all'")
    parser.add_argument("--depth-noise", choices=["off", "kinect"], default="off",
                        help="sensor noise on the written depth (sim.depth_noise; off by default)")
    parser.add_argument("--rgb-noise", type=rgb_noise_choice, default="d435",
                        help="colour-sensor noise on the written RGB (sim.rgb_noise): the benchmark's default, a "
                             "RealSense D435-like colour camera, so a network trains on the images it is judged on; "
                             "'d435+jpeg:Q' adds JPEG compression, 'off' writes the exact render")
    parser.add_argument("--collision", choices=["auto", "coacd", "hull"], default=None,
                        help="clutter mode: collision geometry: coacd where non-convex (auto, the default), always "
                             "coacd, or one hull (bench mode uses the benchmark's)")
    parser.add_argument("--backend", choices=["local", "ray"], default="local",
                        help="local: --workers spawned processes; ray: each scene a task on a Ray cluster (sim.ray_pool; "
                             "this process writes every file; docs/ray.md)")
    parser.add_argument("--ray-address", help="join this Ray cluster (default: a new local instance of --workers CPUs "
                                              "on 127.0.0.1)")


def run(args: argparse.Namespace) -> int:
    import logging
    import sys

    from tqdm import tqdm

    from envs.errors import EnvConfigError
    from envs.pile import CLUTTER_OBJECTS, ClutterConfig
    from sim.collision import CollisionSettings
    from sim.depth_noise import parse_depth_noise
    from sim.rgb_noise import parse_rgb_noise
    from sim.errors import SimError
    from sim.generate import ClutterScenes, GenerateConfig, generate
    from sim.objects import MODELS_ENV_VAR
    from sim.scene import SceneConfig

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    writable_folder(args.out)
    models_dir = args.models_dir or os.environ.get(MODELS_ENV_VAR) or None
    sizes = ("min_objects", "max_objects") if args.scene == "single" else ()
    clutter_only = [f"--{name.replace('_', '-')}" for name in (*sizes, "collision") if getattr(args, name) is not None]
    if args.mode == "clutter" and args.scene != "single":
        print("t6d generate: --scene chooses bench mode's scenes; clutter mode's scenes are its own", file=sys.stderr)
        return 2
    if args.mode == "bench" and clutter_only:
        print(f"t6d generate: {', '.join(clutter_only)} set the clutter scenes; --mode bench draws the benchmark's "
              "own scenes (its objects, collision geometry and viewpoints)", file=sys.stderr)
        return 2
    if args.camera == "wrist" and (args.mode != "bench" or args.scene != "single"):
        print("t6d generate: --camera wrist renders bench mode's single scenes (--mode bench --scene single)",
              file=sys.stderr)
        return 2
    if args.wrist_image and args.camera != "wrist":
        print("t6d generate: --wrist-image is for --camera wrist", file=sys.stderr)
        return 2
    if args.mode == "clutter" and args.objects != "all":
        print("t6d generate: --objects chooses bench mode's targets; clutter scenes draw from every object",
              file=sys.stderr)
        return 2
    try:
        source = ClutterScenes()
        if args.mode == "bench":
            from benchmark.training_scenes import BenchPileScenes, BenchScenes, BenchWristScenes
            from sim.objects import ObjectLibrary

            obj_ids = ()
            if args.objects != "all":
                library = ObjectLibrary.load(models_dir) if models_dir else ObjectLibrary.standins()
                obj_ids = tuple(library.select(args.objects))
            source = (BenchPileScenes(obj_ids) if args.scene == "clutter" else
                      BenchWristScenes(obj_ids) if args.camera == "wrist" else BenchScenes(obj_ids))
        lo, hi = (CLUTTER_OBJECTS if args.scene == "clutter" else (1, 10))
        n_objects = (args.min_objects or lo, args.max_objects or hi)
        if args.mode == "bench" and args.scene == "clutter":
            ClutterConfig(n_objects=n_objects)  # the benchmark's pile bounds, checked here and not in a worker
        camera = {}
        if args.camera == "wrist":
            from envs.robots.wrist_camera import DEFAULT_WRIST_IMAGE, wrist_intrinsics

            camera = {"intrinsics": wrist_intrinsics(args.wrist_image or DEFAULT_WRIST_IMAGE)}  # camera.json's
        config = GenerateConfig(
            images_per_scene=args.images_per_scene, **camera, seed=args.seed, split=args.split,
            shadows=not args.no_shadows, depth_noise=parse_depth_noise(args.depth_noise),
            rgb_noise=parse_rgb_noise(args.rgb_noise),
            scene=SceneConfig(n_objects=n_objects, collision=CollisionSettings(method=args.collision or "auto")),
        )
        bar = tqdm(total=args.scenes * args.images_per_scene, unit="img", desc="generate")
        summaries = generate(args.out, models_dir, args.scenes, config, workers=args.workers,
                             on_scene=lambda s: bar.update(s["images"]), source=source, backend=args.backend,
                             ray_address=args.ray_address)
        bar.close()
    except (SimError, EnvConfigError, KeyError, ValueError) as e:
        print(f"t6d generate: error: {e}", file=sys.stderr)
        return 2
    skipped = args.scenes - len(summaries)
    unsettled = sum(not s["settled"] for s in summaries)
    fell = sum(len(s["fell_off"]) for s in summaries)
    print(f"wrote {len(summaries)} scenes ({skipped} already complete) to {args.out}; "
          f"{unsettled} did not settle in time, {fell} objects fell off the table")
    return 0
