"""``t6d eval``: score a trained T6D-Direct on a BOP split as the paper does.

Prints and writes the per-object table (AUC of ADD-S, AUC of ADD(-S), ADD(-S) 0.1d) and the
median errors of the estimates it scored (along the camera ray and across it [mm], rotation
[deg]), writes the predictions as a BOP results CSV (``t6d-direct_<dataset>-<split>.csv``, for
bop_toolkit), and reports the inference time per image.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", required=True, help="a T6D-Direct checkpoint (model.safetensors)")
    parser.add_argument("--data", required=True, help="BOP dataset root")
    parser.add_argument("--split", default="test")
    parser.add_argument("--keyframes", help="PoseCNN keyframe list (e.g. keyframe.txt): evaluate those images only")
    parser.add_argument("--bop19-targets", action="store_true",
                        help="evaluate the images of <data>/test_targets_bop19.json only")
    parser.add_argument("--models-dir", help="object models for the metrics (default: <data>/models)")
    parser.add_argument("--symmetry", choices=["posecnn", "bop"], default="posecnn",
                        help="which objects ADD(-S) scores with ADD-S")
    parser.add_argument("--score-threshold", type=float, default=0.1)
    parser.add_argument("--recall-threshold", type=float,
                        help="score a detection needs to count in the visibility table (recall on instances >= 30 %% "
                             "visible, false positives per frame; default: --score-threshold, and at least it)")
    parser.add_argument("--zoom", action="store_true",
                        help="with the zoom-in pass (t6d+zoom: each detection's pose from a crop around it, "
                             "t6d.zoom), run as the benchmark runs it, one full-size image at a time")
    parser.add_argument("--out", help="folder for table.md, table.csv, median_errors.md, the BOP CSV and summary.json")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int)


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from sim.objects import ObjectLibrary
    from t6d.checkpoint import load_model
    from t6d.dataset import BopPoseDataset, read_bop19_targets, read_keyframes
    from sim.errors import SimError
    from t6d.errors import T6DError
    from t6d.evaluate import evaluate_model
    from t6d.metrics import symmetric_obj_ids
    from t6d.visibility import visibility_summary, visibility_to_markdown
    from t6d.pose_table import (median_errors, median_errors_to_markdown, save_bop_results, table_to_csv,
                                table_to_markdown)

    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        model = load_model(args.checkpoint, device=args.device)
        images = None
        if args.keyframes:
            images = read_keyframes(args.keyframes)
        elif args.bop19_targets:
            images = read_bop19_targets(Path(args.data) / "test_targets_bop19.json")
        dataset = BopPoseDataset(args.data, args.split, model.config.obj_ids, 0.0,
                                 tuple(model.config.input_size) or None, images=images)
        library = ObjectLibrary.load(args.models_dir or args.data)
        points = {o.obj_id: o.points for o in library}
        diameters = {o.obj_id: o.diameter for o in library}
        symmetric = symmetric_obj_ids(args.symmetry)
        result = evaluate_model(model, dataset, points, diameters, args.score_threshold, symmetric_ids=symmetric,
                                zoom=args.zoom)
    except (T6DError, SimError, ValueError, KeyError) as e:
        print(f"t6d eval: {e}", file=sys.stderr)
        return 2
    table = table_to_markdown(result.rows)
    errors = median_errors(result.records)
    errors_table = median_errors_to_markdown(errors, symmetric)
    print(table)
    print("Median errors of the picked estimates (detected instances):\n" + errors_table)
    visibility = None
    if any(np.isfinite(g.visib_fract) for g in result.gts):  # the split says how visible each object is
        recall_threshold = max(args.score_threshold, args.recall_threshold or args.score_threshold)
        visibility = visibility_summary(result.gts, result.records, result.estimates, recall_threshold)
        print("Against the visible fraction:\n" + visibility_to_markdown(visibility))
    print(f"{len(dataset)} images, inference {1000 * result.seconds_per_image:.1f} ms/image on {args.device}")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "table.md").write_text(table + "\n")
        (out / "table.csv").write_text(table_to_csv(result.rows))
        (out / "median_errors.md").write_text(errors_table)
        if visibility is not None:
            (out / "visibility.md").write_text(visibility_to_markdown(visibility))
        dataset_name = Path(args.data).resolve().name
        save_bop_results(out / f"t6d-direct_{dataset_name}-{args.split}.csv", result.estimates)
        mean = result.mean
        (out / "summary.json").write_text(json.dumps({
            "checkpoint": str(args.checkpoint), "data": str(args.data), "split": args.split, "images": len(dataset),
            "auc_adds": mean.auc_adds, "auc_add_s": mean.auc_add_s, "acc_add_s_01d": mean.acc_add_s_01d,
            "median_errors": {str(key): m for key, m in errors.items()}, "visibility": visibility,
            "seconds_per_image": result.seconds_per_image, "device": args.device, "zoom": args.zoom}, indent=2))
        print(f"written to {out}")
    return 0
