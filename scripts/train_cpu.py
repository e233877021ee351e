"""The CPU training run (not a test): does T6D-Direct learn on a 2-core machine?

1. Writes a synthetic BOP dataset of a few YCB objects (``T6D_MODELS_DIR``, else the
   stand-ins) at 320x240 with the YCB-Video intrinsics halved: a training split and a held-out
   ``test`` split of other scenes (another seed).
2. Trains the ``cpu`` preset (ResNet-18 pretrained on the training masks, no encoder, 3 decoder
   layers, 120x160 network input) from scratch.
3. Scores the model and the trivial baseline (the training set's mean pose per class, given
   the ground-truth detections) on the held-out scenes: AUC of ADD-S, AUC of ADD(-S).

    python scripts/train_cpu.py --work runs/cpu [--objects 4,5,10,14,21] [--iterations 2500] [--threads 1]

Reruns reuse the data and resume the training (``--resume``) in ``--work``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is imported

import torch  # noqa: E402

from sim.camera import YCBV_INTRINSICS, Intrinsics
from sim.generate import GenerateConfig, prepare_output, write_scene
from sim.objects import ObjectLibrary
from sim.scene import SceneConfig
from t6d.baseline import MeanPoseBaseline
from t6d.checkpoint import load_model
from t6d.dataset import BopPoseDataset
from t6d.evaluate import evaluate_model, ground_truth, summarise
from t6d.pose_table import table_to_markdown
from t6d.train import TRAIN_STATE, cpu_config, train

# The YCB-Video camera at half resolution. Halving a 640x480 image with pixel-centre
# alignment maps x to (x + 0.5) / 2 - 0.5, hence the -0.25 px on the principal point: a model
# trained here sees what predict() makes of a full-resolution YCB-Video image.
K = YCBV_INTRINSICS
HALF = Intrinsics(320, 240, K.fx / 2, K.fy / 2, K.cx / 2 - 0.25, K.cy / 2 - 0.25)


def write_split(root: Path, library: ObjectLibrary, split: str, scenes: int, images: int, seed: int) -> None:
    config = GenerateConfig(images_per_scene=images, seed=seed, split=split, shadows=False, intrinsics=HALF,
                            scene=SceneConfig(n_objects=(min(2, len(library)), len(library))))
    if (root / "camera.json").is_file() and all(s in _split_dir(root, split)[1] for s in range(scenes)):
        return  # complete (possibly by an earlier version of the generator)
    split_dir, done = prepare_output(root, library, config) if split == "train_synt" else _split_dir(root, split)
    todo = [s for s in range(scenes) if s not in done]
    start = time.perf_counter()
    for k, scene_id in enumerate(todo, 1):
        write_scene(library, split_dir, scene_id, config)
        if k % 20 == 0 or k == len(todo):
            print(f"  {split}: {k}/{len(todo)} scenes, {time.perf_counter() - start:.0f} s", flush=True)


def _split_dir(root: Path, split: str) -> tuple[Path, set[int]]:
    d = root / split
    d.mkdir(parents=True, exist_ok=True)
    return d, {int(p.name) for p in d.iterdir() if p.is_dir() and p.name.isdigit()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--work", default="runs/cpu")
    p.add_argument("--objects", default="4,5,10,14,21", help="BOP ids (default: soup can, mustard, banana, mug, foam brick)")
    p.add_argument("--train-scenes", type=int, default=300)
    p.add_argument("--test-scenes", type=int, default=30)
    p.add_argument("--images-per-scene", type=int, default=5)
    p.add_argument("--iterations", type=int, default=2500)
    p.add_argument("--input-size", default="120,160", help="H,W the network sees (240,320 costs ~4x more per "
                                                            "iteration)")
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--class-head-layers", type=int, default=3, help="3: the paper's class MLP; 1: DETR's Linear")
    p.add_argument("--pretrain-iterations", type=int, default=600,
                   help="backbone segmentation pretraining first (t6d.pretrain); 0 = from scratch")
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    work = Path(args.work)
    data = work / "data"
    obj_ids = tuple(int(i) for i in args.objects.split(","))
    library = ObjectLibrary.from_env().subset(obj_ids)
    print(f"objects: {[o.name for o in library]} ({library.source})")

    t0 = time.perf_counter()
    write_split(data, library, "train_synt", args.train_scenes, args.images_per_scene, seed=0)
    write_split(data, library, "test", args.test_scenes, args.images_per_scene, seed=1)
    t_data = time.perf_counter() - t0

    size = tuple(int(v) for v in args.input_size.split(","))
    config = cpu_config(data=str(data), obj_ids=obj_ids, val_split="test", iterations=args.iterations,
                        lr_drop=int(args.iterations * 0.85), batch_size=args.batch_size, micro_batch=args.batch_size,
                        pretrain_iterations=args.pretrain_iterations)
    config = dataclasses.replace(config, model={**config.model, "input_size": size,
                                                "class_head_layers": args.class_head_layers})
    t0 = time.perf_counter()
    model_path = train(config, work / "train", resume=(work / "train" / TRAIN_STATE).is_file())
    t_train = time.perf_counter() - t0

    model = load_model(model_path)
    test = BopPoseDataset(data, "test", obj_ids, 0.0, tuple(model.config.input_size))
    models = ObjectLibrary.load(data)
    points = {o.obj_id: o.points for o in models}
    diameters = {o.obj_id: o.diameter for o in models}
    result = evaluate_model(model, test, points, diameters, config.score_threshold)
    train_set = BopPoseDataset(data, "train_synt", obj_ids, config.min_visib_fract)
    baseline = MeanPoseBaseline.fit(ground_truth(train_set))
    gts = ground_truth(test)
    _, baseline_rows = summarise(gts, baseline.estimates(gts), points, diameters)

    report = {
        "objects": [o.name for o in library], "train_images": len(train_set), "test_images": len(test),
        "data_seconds": round(t_data, 1), "train_seconds": round(t_train, 1), "iterations": args.iterations,
        "model": {"auc_adds": result.mean.auc_adds, "auc_add_s": result.mean.auc_add_s,
                  "acc_add_s_01d": result.mean.acc_add_s_01d, "seconds_per_image": result.seconds_per_image},
        "baseline": {k: getattr(baseline_rows[-1], k) for k in ("auc_adds", "auc_add_s", "acc_add_s_01d")},
        "train_config": dataclasses.asdict(config),
    }
    (work / "report.json").write_text(json.dumps(report, indent=2, default=list))
    print("\nT6D-Direct (cpu preset), held-out scenes:\n" + table_to_markdown(result.rows))
    print("\nMean-pose baseline (ground-truth detections), same scenes:\n" + table_to_markdown(baseline_rows))
    print(f"\ndata {t_data:.0f} s, training {t_train:.0f} s ({args.iterations} iterations), "
          f"inference {1000 * result.seconds_per_image:.0f} ms/image; report: {work / 'report.json'}")


if __name__ == "__main__":
    main()
