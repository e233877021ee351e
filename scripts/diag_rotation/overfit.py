"""Overfit the cpu preset on the images of one split, with the project's own setup, pretraining,
optimiser, clipping and criterion (t6d.train), optionally with another weight on loss_rot; then the
rotation error on those same images (eval mode, the query most confident in the object's class).

usage: python overfit.py DATA OUT [--iterations N] [--pretrain N] [--rot-weight W] [--augment]
"""
import os as _os
import sys as _sys

# Import this worktree's t6d / sim (the venv's editable install points at another checkout).
_sys.path.insert(0, _os.path.dirname(_os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))))  # the repository

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np
import torch

torch.set_num_threads(1)

from t6d.dataset import collate
from t6d.pretrain import pretrain_backbone
from t6d.rotation import geodesic_distance
from t6d.train import BatchStream, batch_normalizers, cpu_config, param_groups, setup

p = argparse.ArgumentParser()
p.add_argument("data")
p.add_argument("out")
p.add_argument("--iterations", type=int, default=250)
p.add_argument("--pretrain", type=int, default=100)
p.add_argument("--rot-weight", type=float, default=None, help="weight of loss_rot (default: the criterion's 0.05)")
p.add_argument("--augment", action="store_true")
p.add_argument("--split", default="train_synt")
p.add_argument("--init", help="state dict to start from (e.g. another run's pretrained.pt); skips pretraining")
args = p.parse_args()

out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)
config = cpu_config(data=args.data, train_split=args.split, obj_ids=(4, 5, 10, 14, 21), augment=args.augment,
                    iterations=args.iterations, lr_drop=10 ** 9, workers=0, val_every=0)
run = setup(config, torch.device("cpu"))
model, crit, ds = run.model, run.criterion, run.train_set
if args.rot_weight is not None:
    crit.weight_dict["loss_rot"] = args.rot_weight
print(f"{len(ds)} images; weights {crit.weight_dict}")
if args.init:
    from t6d.checkpoint import read_state_dict
    state = read_state_dict(args.init) if args.init.endswith(".safetensors") else torch.load(args.init, map_location="cpu")
    print("init:", model.load_state_dict(state, strict=False))
elif args.pretrain:
    pretrain_backbone(model, ds, args.pretrain, config.micro_batch, config.pretrain_lr, config.seed, out / "pretrain.csv")
    torch.save(model.state_dict(), out / "pretrained.pt")
opt = torch.optim.AdamW(param_groups(model, config), lr=config.lr, weight_decay=config.weight_decay)
stream = BatchStream(len(ds), config.batch_size, config.seed)
log = open(out / "losses.csv", "w", newline="")
w = None
t0 = time.time()
for it in range(args.iterations):
    model.train()
    batch = stream.batch(it)
    x, targets, _ = collate([ds[k] for k in batch])
    norm = batch_normalizers(crit, ds, batch, model.config.num_queries)
    losses = crit(model(x), targets, norm)
    loss = crit.weighted_total(losses)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), config.clip_max_norm)
    opt.step()
    row = {"iteration": it + 1, **{k: float(losses[k]) for k in ("loss_ce", "loss_giou", "loss_trans", "loss_rot")}}
    if w is None:
        w = csv.DictWriter(log, fieldnames=list(row))
        w.writeheader()
    w.writerow(row)
    log.flush()
    if (it + 1) % 25 == 0:
        print(f"it {it + 1}: " + ", ".join(f"{k} {v:.4f}" for k, v in row.items() if k != "iteration")
              + f" ({time.time() - t0:.0f} s)", flush=True)

# Rotation error on the same images, eval mode (no augmentation), the query most confident in the class.
ds.augment = None
model.eval()
errs = {}
with torch.inference_mode():
    for k in range(len(ds)):
        x, target, _ = ds[k]
        o = model(x[None])
        prob = o.logits[0].softmax(-1)[:, :-1]
        for j in range(len(target.labels)):
            lab = int(target.labels[j])
            q = int(prob[:, lab].argmax())
            e = float(np.degrees(geodesic_distance(o.rotation[0, q], target.rotation[j])))
            errs.setdefault(model.config.obj_ids[lab], []).append(e)
summary = {str(k): {"n": len(v), "median_deg": float(np.median(v)), "below_15deg": float(np.mean(np.array(v) < 15))}
           for k, v in sorted(errs.items())}
allv = [e for v in errs.values() for e in v]
summary["all"] = {"n": len(allv), "median_deg": float(np.median(allv)), "below_15deg": float(np.mean(np.array(allv) < 15))}
print(json.dumps(summary, indent=1))
(out / "rot_error.json").write_text(json.dumps(summary, indent=1))
from t6d.checkpoint import save_model
save_model(model, out / "model.safetensors")
