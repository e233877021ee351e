"""The stage rule of the 21-object T6D-Direct (docs/ycbv21_plan.md), measured: a stage's held-out
figures beside the previous stage's (or, for stage 1, the mean-pose baseline's and bench5's on its
five objects), and the verdict.

    python scripts/ycbv21_rule.py --stage runs/y21/train_s1/model.safetensors --train runs/y21/data \\
        --single runs/y21/test_single --piles runs/y21/test_piles [--previous C] [--out runs/y21/rule1.json]

fp32 as saved, score threshold 0.1 for the AUCs (the PoseCNN protocol); the detection recall on
instances >= 30 % visible at ``--recall-threshold`` (default 0.36, bench5's card threshold, until a
21-object card fixes its own). "Pooled" is the mean over the objects of each object's figure on
the single-scene and pile images together (each instance once).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

BENCH5_OBJECTS = (4, 5, 10, 14, 21)


def held_out(model, root: str):
    """The split's ground truth and the model's estimates (threshold 0.1)."""
    from t6d.dataset import BopPoseDataset
    from t6d.evaluate import ground_truth, predict_dataset

    dataset = BopPoseDataset(root, "test", model.config.obj_ids, 0.0, tuple(model.config.input_size) or None)
    estimates, _ = predict_dataset(model, dataset, 0.1)
    return ground_truth(dataset), estimates


def figures(gts, estimates, library, recall_threshold: float, objects=None) -> dict:
    from t6d.evaluate import summarise
    from t6d.visibility import recall_at_visibility

    if objects is not None:
        keep = set(objects)
        gts = [g for g in gts if g.obj_id in keep]
        estimates = [e for e in estimates if e.obj_id in keep]
    points = {o.obj_id: o.points for o in library}
    diameters = {o.obj_id: o.diameter for o in library}
    records, rows = summarise(gts, estimates, points, diameters)
    mean = next(r for r in rows if r.name == "MEAN")
    hit, n = recall_at_visibility(gts, records, recall_threshold)
    return {"auc_adds": 100 * mean.auc_adds, "auc_add_s": 100 * mean.auc_add_s, "acc_01d": 100 * mean.acc_add_s_01d,
            "recall": 100 * hit / n if n else None, "instances": len(gts)}


def main(argv=None) -> int:
    from sim.objects import ObjectLibrary
    from t6d.baseline import MeanPoseBaseline
    from t6d.checkpoint import load_model
    from t6d.dataset import BopPoseDataset
    from t6d.evaluate import ground_truth
    from t6d.shipped import shipped_paths

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stage", required=True)
    p.add_argument("--previous", help="the previous stage's checkpoint (stage k > 1)")
    p.add_argument("--train", required=True, help="the stage's training data (the baseline's mean poses)")
    p.add_argument("--train-splits", default="train_synt,train_piles_b")
    p.add_argument("--single", required=True)
    p.add_argument("--piles", required=True)
    p.add_argument("--recall-threshold", type=float, default=0.36)
    p.add_argument("--out")
    args = p.parse_args(argv)

    model = load_model(args.stage)
    library = ObjectLibrary.load(args.single)
    sets = {name: held_out(model, root) for name, root in (("single", args.single), ("piles", args.piles))}
    pooled = (sets["single"][0] + sets["piles"][0], sets["single"][1] + sets["piles"][1])
    out = {"stage": args.stage, "recall_threshold": args.recall_threshold,
           "single": figures(*sets["single"], library, args.recall_threshold),
           "piles": figures(*sets["piles"], library, args.recall_threshold),
           "pooled": figures(*pooled, library, args.recall_threshold)}
    if args.previous:
        prev = load_model(args.previous)
        psets = {name: held_out(prev, root) for name, root in (("single", args.single), ("piles", args.piles))}
        ppooled = (psets["single"][0] + psets["piles"][0], psets["single"][1] + psets["piles"][1])
        out["previous"] = {"single": figures(*psets["single"], library, args.recall_threshold),
                           "piles": figures(*psets["piles"], library, args.recall_threshold),
                           "pooled": figures(*ppooled, library, args.recall_threshold)}
        d_auc = out["pooled"]["auc_add_s"] - out["previous"]["pooled"]["auc_add_s"]
        d_recall = out["piles"]["recall"] - out["previous"]["piles"]["recall"]
        earns = (d_auc >= 1.5 or d_recall >= 3.0) and d_auc >= -1.0 and d_recall >= -1.0
        out["verdict"] = {"rule": 2, "pooled_auc_add_s_gain": d_auc, "pile_recall_gain": d_recall, "earns_next": earns}
    else:
        train = BopPoseDataset(args.train, args.train_splits.split(","), model.config.obj_ids, 0.1)
        baseline = MeanPoseBaseline.fit(ground_truth(train))
        out["baseline_pooled"] = figures(pooled[0], baseline.estimates(pooled[0]), library, args.recall_threshold)
        bench5 = load_model(shipped_paths()[0])
        b5 = held_out(bench5, args.single)
        out["bench5_single_five"] = figures(*b5, library, args.recall_threshold, BENCH5_OBJECTS)
        out["stage_single_five"] = figures(*sets["single"], library, args.recall_threshold, BENCH5_OBJECTS)
        a = out["pooled"]["auc_add_s"] - out["baseline_pooled"]["auc_add_s"]
        b = out["stage_single_five"]["auc_add_s"] - out["bench5_single_five"]["auc_add_s"]
        out["verdict"] = {"rule": 1, "over_baseline": a, "five_objects_against_bench5": b,
                          "earns_next": a >= 15.0 and b >= -10.0}
    text = json.dumps(out, indent=1)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
