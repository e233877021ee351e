"""The criterion's terms for a checkpoint on a split, with batch norm in eval mode (running statistics)
and in train mode (batch statistics, batches of 8; dropout off), and the rotation error of the matched query."""
import os as _os
import sys as _sys

# Import this worktree's t6d / sim (the venv's editable install points at another checkout).
_sys.path.insert(0, _os.path.dirname(_os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))))  # the repository

import sys
import numpy as np, torch
torch.set_num_threads(1)
from sim.objects import ObjectLibrary
from t6d.checkpoint import load_model
from t6d.dataset import BopPoseDataset, collate
from t6d.models.criterion import build_criterion
from t6d.object_models import ObjectModels
from t6d.rotation import geodesic_distance

ckpt, data, split = sys.argv[1:4]
model = load_model(ckpt)
lib = ObjectLibrary.load(data).subset(model.config.obj_ids)
crit = build_criterion(ObjectModels.from_library(lib))
ds = BopPoseDataset(data, split, model.config.obj_ids, 0.1, tuple(model.config.input_size))
for mode in ("eval", "train-bn"):
    model.eval()
    if mode == "train-bn":
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.train()
    sums, n, errs = {}, 0, []
    with torch.no_grad():
        for s in range(0, len(ds), 8):
            x, targets, _ = collate([ds[i] for i in range(s, min(s + 8, len(ds)))])
            out = model(x)
            losses = crit(out, targets)
            for k in ("loss_ce", "loss_giou", "loss_rot", "loss_trans"):
                sums[k] = sums.get(k, 0.0) + float(losses[k]) * len(targets)
            n += len(targets)
            for b, (src, tgt) in enumerate(crit.matcher(out, targets)):
                errs += list(np.degrees(geodesic_distance(out.rotation[b, src], targets[b].rotation[tgt]).numpy()))
    print(f"{split} {mode}: " + ", ".join(f"{k} {v / n:.4f}" for k, v in sums.items())
          + f"; matched-query rotation error median {np.median(errs):.1f} deg")
