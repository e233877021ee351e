"""How much of the gradient each weighted loss term sends into the shared parameters (backbone, transformer)
and into its own head, for a checkpoint on one batch of 8 training images."""
import os as _os
import sys as _sys

# Import this worktree's t6d / sim (the venv's editable install points at another checkout).
_sys.path.insert(0, _os.path.dirname(_os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))))  # the repository

import sys
import torch
torch.set_num_threads(1)
from sim.objects import ObjectLibrary
from t6d.checkpoint import load_model
from t6d.dataset import BopPoseDataset, collate
from t6d.models.criterion import build_criterion
from t6d.object_models import ObjectModels

ckpt, data, split = sys.argv[1:4]
model = load_model(ckpt)
model.train()
lib = ObjectLibrary.load(data).subset(model.config.obj_ids)
crit = build_criterion(ObjectModels.from_library(lib))
ds = BopPoseDataset(data, split, model.config.obj_ids, 0.1, tuple(model.config.input_size))
x, targets, _ = collate([ds[i] for i in range(0, 64, 8)])
torch.manual_seed(0)
out = model(x)
losses = crit(out, targets)
groups = {"shared (backbone+proj+transformer+queries)": [p for n, p in model.named_parameters()
          if n.startswith(("backbone", "input_proj", "transformer", "query_embed")) and p.requires_grad],
          "rotation head": list(model.rotation_embed.parameters())}
terms = {"ce": ["loss_ce"], "bbox": ["loss_bbox"], "giou": ["loss_giou"], "trans": ["loss_trans"], "rot": ["loss_rot"]}
for name, keys in terms.items():
    sel = {k: v for k, v in losses.items() if k.rsplit("_", 1)[0] in keys or k in keys}
    total = crit.weighted_total(sel)
    grads = torch.autograd.grad(total, [p for g in groups.values() for p in g], retain_graph=True, allow_unused=True)
    i = 0
    msg = []
    for g, ps in groups.items():
        gg = grads[i:i + len(ps)]
        i += len(ps)
        norm = torch.sqrt(sum((t ** 2).sum() for t in gg if t is not None)) if any(t is not None for t in gg) else torch.tensor(0.)
        msg.append(f"{g}: {float(norm):.2e}")
    print(f"{name:6s} weighted value {float(total):.4f}; grad norm " + "; ".join(msg))
