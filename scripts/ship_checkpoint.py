"""Make the shipped T6D-Direct checkpoint from a training run, and measure what shipping costs.

1. Scores the trained float32 model (``<run>/model.safetensors``) on the held-out split, next to
   the mean-pose baseline (the training set's mean pose per class, given the ground-truth
   detections) and, optionally, a previous model (e.g. the cpu3 run), all on the same images.
2. Writes the weights in float16 (half the size; the package limit is 25 MB), reloads them and
   scores them again: the fp16 / fp32 difference of every metric, per object, is printed (the
   baseline of this comparison is the fp32 model). Refuses to ship when an AUC moves > 0.5 points,
   or the 0.1d accuracy of an object by more than one of its instances (a pose whose error lies
   within fp16's rounding of the threshold flips either way: 100 / N points).
3. Writes ``t6d/weights/<name>.safetensors`` and the card data ``<name>.json`` (objects, how the
   data and the model were made, the measured table, and ``score_threshold``: the class
   probability that keeps the most right detections net of false ones on the held-out single
   images and, with ``--clutter``, the clutter images (``t6d.evaluate.detection_score_threshold``),
   which ``t6d bench --estimator t6d`` uses for this checkpoint unless ``--score-threshold`` is
   given). ``MODEL_CARD.md`` is written by hand from it.

    T6D_MODELS_DIR=../shared/ycb python scripts/ship_checkpoint.py --run runs/bench5/train \\
        --data runs/bench5/data --split test [--compare runs/cpu3/train/model.safetensors]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import torch

from sim.objects import ObjectLibrary
from t6d.baseline import MeanPoseBaseline
from t6d.checkpoint import load_model, save_model
from t6d.dataset import BopPoseDataset
from t6d.errors import T6DError
from t6d.estimators.network import zoom_crops_for
from t6d.evaluate import detection_score_threshold, evaluate_model, ground_truth, predict_dataset, summarise
from t6d.pose_table import table_to_markdown
from t6d.shipped import SHIPPED_NAME, WEIGHTS_DIR
from t6d.train import TrainConfig

METRICS = ("auc_adds", "auc_add_s", "acc_add_s_01d")
# The benchmark's default threshold for the shipped model (`t6d.evaluate.detection_score_threshold`):
# the class probability that keeps the most right detections net of false ones on the held-out single
# and clutter sets. Its predecessor, the 99 % recall quantile of the 160 held-out single images raised
# above their false classes, was set by the two lowest right scores there: stage 18's 0.991 kept 183 of
# 200 targets on benchmark images (seeds 100000-100039) and 12 of 424 held-out clutter instances.


def _rows(rows) -> dict:
    return {r.name: {m: 100 * getattr(r, m) for m in METRICS} for r in rows}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", required=True, help="training run folder (model.safetensors, train_config.json)")
    p.add_argument("--data", required=True, help="the BOP dataset root it was trained on")
    p.add_argument("--split", default="test", help="held-out split")
    p.add_argument("--compare", help="another checkpoint to score on the same images")
    p.add_argument("--name", default=SHIPPED_NAME)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--zoom", action="store_true",
                   help="also score the zoom-in pass (t6d+zoom) of this model, and of --compare when it was trained on crops, "
                        "on the same images (the model must have been trained on crops)")
    p.add_argument("--clutter", help="a second held-out BOP dataset root (its --split), e.g. clutter scenes: scored as "
                                      "its own tables for this model, --compare and the mean-pose baseline")
    p.add_argument("--card", default="{}", help="JSON object merged into the card (commands, seeds, times)")
    args = p.parse_args()
    try:
        extra_card = json.loads(args.card)
    except json.JSONDecodeError as e:
        raise SystemExit(f"--card: not a JSON object ({e})") from e
    if not isinstance(extra_card, dict):
        raise SystemExit("--card: not a JSON object")
    torch.set_num_threads(args.threads)
    run, data = Path(args.run), Path(args.data)
    for needed in (run / "train_config.json", run / "model.safetensors", data / "models"):
        if not needed.exists():
            raise SystemExit(f"--run / --data: {needed} does not exist")
    train_config = json.loads((run / "train_config.json").read_text())
    obj_ids = tuple(train_config["obj_ids"])
    fp32 = load_model(run / "model.safetensors").eval()
    if args.zoom:  # refused here, not after the weights below are written
        try:
            zoom_crops_for(fp32.config)
        except T6DError as e:
            raise SystemExit(f"--zoom: {e}") from e
    sets: dict = {}

    def held_out_set(root: Path, input_size) -> BopPoseDataset:
        """The held-out split of ``root`` at ``input_size``, read once (annotations and masks)."""
        key = (str(root), tuple(input_size))
        if key not in sets:
            sets[key] = BopPoseDataset(root, args.split, obj_ids, 0.0, tuple(input_size))
        return sets[key]

    test = held_out_set(data, fp32.config.input_size)
    models = ObjectLibrary.load(data)
    points = {o.obj_id: o.points for o in models}
    diameters = {o.obj_id: o.diameter for o in models}
    thr = train_config.get("score_threshold", 0.1)

    t0 = time.perf_counter()
    # one pass at threshold 0: the threshold rule needs every detection, the table those at `thr`
    gts, (all_estimates, seconds_per_image) = ground_truth(test), predict_dataset(fp32, test, 0.0)
    _, rows32 = summarise(gts, [e for e in all_estimates if e.score >= thr], points, diameters)
    threshold_sets = [(gts, all_estimates)]
    if args.clutter:  # the clutter set's own pass at threshold 0, for the threshold only
        c_test32 = held_out_set(Path(args.clutter), fp32.config.input_size)
        threshold_sets.append((ground_truth(c_test32), predict_dataset(fp32, c_test32, 0.0)[0]))
    chosen = detection_score_threshold(threshold_sets)
    bench_thr = chosen.threshold
    print(f"score threshold {chosen.describe()} (single{' and clutter' if args.clutter else ''} held-out sets)")
    print(f"fp32 model, {len(test)} held-out images ({time.perf_counter() - t0:.0f} s):\n"
          + table_to_markdown(rows32))
    with tempfile.TemporaryDirectory() as tmp:
        half_path = save_model(fp32, Path(tmp) / "half.safetensors", dtype=torch.float16)
        size_mb = half_path.stat().st_size / 2**20
        fp16 = load_model(half_path).eval()
        res16 = evaluate_model(fp16, test, points, diameters, thr)
        a, b = _rows(rows32), _rows(res16.rows)
        worst = max(abs(b[k][m] - a[k][m]) for k in a for m in METRICS[:2])
        flips = {r.name: abs(b[r.name]["acc_add_s_01d"] - a[r.name]["acc_add_s_01d"]) * r.n_instances / 100
                 for r in rows32 if r.obj_id is not None}
        print(f"\nfp16 weights: {size_mb:.1f} MB; largest AUC change vs fp32 (baseline): {worst:.2f} points; "
              f"0.1d accuracy: {max(flips.values()):.0f} instance(s) of an object changed side")
        if worst > 0.5 or max(flips.values()) > 1 + 1e-6:
            raise SystemExit("fp16 changes an AUC by more than 0.5 points or an object's 0.1d accuracy by more than "
                             "one instance: not shipped")
        if size_mb > 25:
            raise SystemExit(f"{size_mb:.1f} MB > 25 MB: not shipped")
        half_bytes = half_path.read_bytes()  # written beside its card at the end, once every table is scored

    train_set = BopPoseDataset(data, TrainConfig.from_dict(train_config).train_splits, obj_ids,
                               train_config["min_visib_fract"])
    baseline = MeanPoseBaseline.fit(ground_truth(train_set))
    _, base_rows = summarise(gts, baseline.estimates(gts), points, diameters)
    print("\nMean-pose baseline (ground-truth detections), same images:\n" + table_to_markdown(base_rows))
    tables = {"fp32": a, "fp16": b, "baseline": _rows(base_rows)}
    times = {"fp32": seconds_per_image}
    if args.zoom:
        res_z = evaluate_model(fp16, test, points, diameters, thr, zoom=True)
        print(f"\nfp16 weights with the zoom-in pass (t6d+zoom), same images, {1000 * res_z.seconds_per_image:.0f} ms/image:\n"
              + table_to_markdown(res_z.rows))
        tables["fp16_zoom"], times["fp16_zoom"] = _rows(res_z.rows), res_z.seconds_per_image
    other = load_model(args.compare).eval() if args.compare else None
    if other is not None:
        other_test = held_out_set(data, other.config.input_size)
        # the zoom-in pass of --compare too, when it was trained on crops (T6DEstimator refuses it otherwise)
        zoomed = args.zoom and bool(other.config.zoom_crops)
        for key, zoom in [("compare", False)] + ([("compare_zoom", True)] if zoomed else []):
            res_o = evaluate_model(other, other_test, points, diameters, thr, zoom=zoom)
            print(f"\n{args.compare}{' with the zoom-in pass' if zoom else ''}, same images:\n" + table_to_markdown(res_o.rows))
            tables[key] = _rows(res_o.rows)
    held_out = {"data": str(data), "split": args.split, "images": len(test), "score_threshold": thr}
    if args.clutter:  # scored with the training data's models of the same objects
        for key, model in (("clutter_fp16", fp16), ("clutter_compare", other)):
            if model is None:
                continue
            c_test = held_out_set(Path(args.clutter), model.config.input_size)
            res_c = evaluate_model(model, c_test, points, diameters, thr)
            print(f"\n{key}, {len(c_test)} images of {args.clutter}:\n" + table_to_markdown(res_c.rows))
            tables[key] = _rows(res_c.rows)
        c_gts = ground_truth(c_test)
        _, c_base = summarise(c_gts, baseline.estimates(c_gts), points, diameters)
        tables["clutter_baseline"] = _rows(c_base)
        held_out["clutter"] = {"data": str(args.clutter), "split": args.split, "images": len(c_test)}
    card = {
        "name": args.name, "objects": {str(i): models.by_id(i).name for i in obj_ids},
        "input_size": list(fp32.config.input_size), "weights_dtype": "float16", "size_mb": round(size_mb, 2),
        "held_out": held_out,
        "score_threshold": bench_thr,
        "score_threshold_rule": "keeps the most right detections net of false ones (a detection of a class absent "
                                f"from its image) on the held-out single{' and clutter' if args.clutter else ''} images: "
                                + chosen.describe(),
        "seconds_per_image": seconds_per_image, "seconds_per_image_by_table": times, "tables": tables, "train_config": train_config,
        **extra_card,
    }
    target, card_path = WEIGHTS_DIR / f"{args.name}.safetensors", WEIGHTS_DIR / f"{args.name}.json"
    WEIGHTS_DIR.mkdir(parents=True, exist_ok=True)
    staged = {target: half_bytes, card_path: (json.dumps(card, indent=1, default=list) + "\n").encode()}
    for path, data_bytes in staged.items():  # both staged first, then swapped in: never new weights beside an old card
        path.with_name(path.name + ".new").write_bytes(data_bytes)
    for path in staged:
        os.replace(path.with_name(path.name + ".new"), path)
    print(f"\nshipped {target} ({size_mb:.1f} MB) and {WEIGHTS_DIR / (args.name + '.json')}")


if __name__ == "__main__":
    main()
