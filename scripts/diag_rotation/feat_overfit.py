"""Cheap overfit test on frozen backbone features: the shipped checkpoint's trunk (eval mode) is run once on
every image, then the rest of the network (input projection, decoder, queries, the four heads: from the
checkpoint, or fresh with --fresh-heads) trains on those 64 images with the project's criterion, AdamW
lr 2e-4, clipping 0.1, batch 8 -- with the rotation loss weighted as given. Reports the rotation error
(matched query) on the training images and on held-out images.

usage: python feat_overfit.py CKPT DATA SPLIT HELD_DATA HELD_SPLIT --rot-weight W --iterations N [--fresh-heads]
"""
import os as _os
import sys as _sys

# Import this worktree's t6d / sim (the venv's editable install points at another checkout).
_sys.path.insert(0, _os.path.dirname(_os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))))  # the repository

import argparse
import time

import numpy as np
import torch

torch.set_num_threads(1)

from sim.objects import ObjectLibrary
from t6d.checkpoint import load_model
from t6d.dataset import BopPoseDataset
from t6d.models import build_model
from t6d.models.criterion import build_criterion
from t6d.object_models import ObjectModels
from t6d.rotation import geodesic_distance

p = argparse.ArgumentParser()
p.add_argument("ckpt"); p.add_argument("data"); p.add_argument("split"); p.add_argument("held_data"); p.add_argument("held_split")
p.add_argument("--rot-weights", default="0.05,5")
p.add_argument("--points", type=int, default=300, help="model points in the loss (subsample, for speed)")
p.add_argument("--iterations", type=int, default=1000)
p.add_argument("--fresh-heads", action="store_true")
p.add_argument("--seed", type=int, default=0)
args = p.parse_args()

model = load_model(args.ckpt)
cfg = model.config
lib = ObjectLibrary.load(args.data).subset(cfg.obj_ids)
crit = build_criterion(ObjectModels.from_library(lib))
sub = torch.from_numpy(np.random.default_rng(0).permutation(crit.points.shape[1])[:args.points])
crit.points = crit.points[:, sub].contiguous()


def features(data, split):
    ds = BopPoseDataset(data, split, cfg.obj_ids, 0.1, tuple(cfg.input_size))
    model.backbone.eval()
    feats, targets = [], []
    with torch.no_grad():
        for k in range(len(ds)):
            x, t, _ = ds[k]
            mask = torch.zeros(1, *x.shape[-2:], dtype=torch.bool)
            f, fm, pos = model.backbone(x[None], mask)
            feats.append((f, fm, pos))
            targets.append(t)
    return feats, targets


def head_forward(batch):
    f = torch.cat([b[0] for b in batch]); fm = torch.cat([b[1] for b in batch]); pos = torch.cat([b[2] for b in batch])
    from t6d.models.t6d_direct import T6DOutput
    from t6d.rotation import rotation_6d_to_matrix
    hs = model.transformer(model.input_proj(f), fm, model.query_embed.weight, pos)[0]
    r6 = model.rotation_embed(hs)
    layers = [T6DOutput(model.class_embed(hs)[i], model.bbox_embed(hs).sigmoid()[i], model.translation_embed(hs)[i],
                        rotation_6d_to_matrix(r6)[i], r6[i]) for i in range(hs.shape[0])]
    out = layers[-1]
    out.aux = layers[:-1]
    return out


def rot_errors(feats, targets):
    model.eval()
    errs = []
    with torch.no_grad():
        for b in range(0, len(feats), 16):
            out = head_forward(feats[b:b + 16])
            tg = targets[b:b + 16]
            for i, (src, tgt) in enumerate(crit.matcher(out, tg)):
                errs += list(np.degrees(geodesic_distance(out.rotation[i, src], tg[i].rotation[tgt]).numpy()))
    return np.array(errs)


t0 = time.time()
train_f, train_t = features(args.data, args.split)
held_f, held_t = features(args.held_data, args.held_split)
print(f"features of {len(train_f)} + {len(held_f)} images in {time.time() - t0:.0f} s", flush=True)
ckpt_state = {k: v.clone() for k, v in model.state_dict().items()}
for w in [float(v) for v in args.rot_weights.split(",")]:
  model.load_state_dict(ckpt_state)
  if args.fresh_heads:
    torch.manual_seed(args.seed)
    fresh = build_model(cfg).state_dict()
    model.load_state_dict({k: (v if k.startswith("backbone") else fresh[k]) for k, v in ckpt_state.items()})
  crit.weight_dict["loss_rot"] = w
  print(f"== loss_rot weight {w}; weights {crit.weight_dict}", flush=True)
  params = [p for n, p in model.named_parameters() if not n.startswith("backbone")]
  opt = torch.optim.AdamW(params, lr=2e-4, weight_decay=1e-4)
  rng = np.random.default_rng(args.seed)
  e0 = rot_errors(train_f, train_t)
  print(f"start: train rot err median {np.median(e0):.1f} deg; held-out {np.median(rot_errors(held_f, held_t)):.1f} deg")
  for it in range(args.iterations):
      model.train()
      idx = rng.choice(len(train_f), 8, replace=False)
      losses = crit(head_forward([train_f[i] for i in idx]), [train_t[i] for i in idx])
      loss = crit.weighted_total(losses)
      opt.zero_grad(set_to_none=True)
      loss.backward()
      torch.nn.utils.clip_grad_norm_(params, 0.1)
      opt.step()
      if (it + 1) % (args.iterations // 2) == 0:
          e = rot_errors(train_f, train_t)
          print(f"it {it + 1}: loss_rot {float(losses['loss_rot']):.4f} loss_ce {float(losses['loss_ce']):.3f} "
                f"loss_giou {float(losses['loss_giou']):.3f}; train rot err median {np.median(e):.1f} deg, "
                f"< 15 deg {100 * np.mean(e < 15):.0f} % ({time.time() - t0:.0f} s)", flush=True)
  eh = rot_errors(held_f, held_t)
  print(f"end: held-out rot err median {np.median(eh):.1f} deg, < 15 deg {100 * np.mean(eh < 15):.0f} %")
