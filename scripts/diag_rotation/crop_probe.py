"""Is the rotation learnable from these images at all, and at which resolution?

A dedicated ResNet-18 (this project's, trainable batch norm, from scratch) regresses the
allocentric rotation (6D) of one ground-truth object crop, class given, with the training's
point-matching loss (ShapeMatch for the brick). Two crops of each instance:
  native: a 64 x 64 window at the one-pass network's scale (the 640 x 480 image at 1/4, as
          the 120 x 160 input), centred on the box: what the one pass can see of the object;
  zoom:   the box fitted to 60 % of a 64 x 64 crop (the zoom-in pass's share).
Train on the training splits' instances, report the median rotation error per object on the
held-out split's instances. Time-limited, one thread.

usage: python crop_probe.py MODE MINUTES OUT_JSON [--data DATA] [--size 64] [--threads 2]

DATA: a BOP root with the training splits train_synt, train_clutter and the held-out split test
(the model card's stage-6 data). Findings: docs/issue21_rotation_diagnosis.md section 11.
"""

import argparse
import json
import time

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from sim.objects import ObjectLibrary
from t6d.dataset import BopPoseDataset
from t6d.models.backbone import ResNet
from t6d.models.criterion import point_distance, symmetric_point_distance
from t6d.rotation import egocentric_to_allocentric, geodesic_distance, rotation_6d_to_matrix

p = argparse.ArgumentParser()
p.add_argument("mode", choices=("native", "zoom"))
p.add_argument("minutes", type=float)
p.add_argument("out")
p.add_argument("--size", type=int, default=64)
p.add_argument("--data", default="/work/runs/s21/data")
p.add_argument("--batch", type=int, default=64)
p.add_argument("--threads", type=int, default=2)
args = p.parse_args()
torch.set_num_threads(args.threads)
torch.manual_seed(0)
OBJ = (4, 5, 10, 14, 21)
S = args.size


def crops(ds):
    xs, labels, Rs = [], [], []
    h, w = ds.image_size
    for i, item in enumerate(ds.items):
        if not len(item.labels):
            continue
        rgb = ds.rgb(i)
        for k in range(len(item.labels)):
            cx, cy, bw, bh = item.boxes[k] * np.array([w, h, w, h])
            s = 0.25 if args.mode == "native" else 0.6 * S / max(bw, bh, 1.0)
            A = np.array([[s, 0, (S - 1) / 2 - s * cx], [0, s, (S - 1) / 2 - s * cy]])
            img = cv2.warpAffine(rgb, A, (S, S), flags=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
            xs.append(img)
            labels.append(item.labels[k])
            R = egocentric_to_allocentric(torch.from_numpy(item.R[k]).double(), torch.from_numpy(item.t[k]).double())
            Rs.append(R.float().numpy())
    x = torch.from_numpy(np.stack(xs)).permute(0, 3, 1, 2).contiguous()
    return x, torch.tensor(labels), torch.from_numpy(np.stack(Rs))


tic = time.time()
train_ds = BopPoseDataset(args.data, ("train_synt", "train_clutter"), OBJ, 0.1)
test_ds = BopPoseDataset(args.data, "test", OBJ, 0.1)
xtr, ltr, Rtr = crops(train_ds)
xte, lte, Rte = crops(test_ds)
print(f"{len(xtr)} train / {len(xte)} test crops in {time.time() - tic:.0f} s", flush=True)
lib = ObjectLibrary.load(args.data)
points = torch.stack([torch.from_numpy(lib.by_id(o).points).float() for o in OBJ])
symmetric = torch.tensor([o == 21 for o in OBJ])
MEAN = torch.tensor([0.485, 0.456, 0.406])[:, None, None]
STD = torch.tensor([0.229, 0.224, 0.225])[:, None, None]


class Net(nn.Module):
    def __init__(self):
        super().__init__()
        self.body = ResNet("resnet18", "batch")
        self.head = nn.Sequential(nn.Linear(512 + len(OBJ), 256), nn.ReLU(), nn.Linear(256, 6))

    def forward(self, x, labels):
        f = self.body(x).mean((-2, -1))
        return rotation_6d_to_matrix(self.head(torch.cat([f, F.one_hot(labels, len(OBJ)).float()], 1)))


def norm(x):
    return ((x.float() / 255.0) - MEAN) / STD


def loss_fn(R_hat, R, labels):
    pts = points[labels]
    sym = symmetric[labels]
    d = point_distance(pts, R, None, R_hat, None)
    if sym.any():
        d = torch.where(sym, torch.zeros_like(d), d)
        d[sym] = symmetric_point_distance(pts[sym], R[sym], None, R_hat[sym], None)
    return d.mean()


def evaluate(net, x, labels, R):
    net.eval()
    errs = []
    with torch.no_grad():
        for s in range(0, len(x), 256):
            R_hat = net(norm(x[s:s + 256]), labels[s:s + 256])
            errs.append(torch.rad2deg(geodesic_distance(R_hat, R[s:s + 256])))
    net.train()
    e = torch.cat(errs)
    return {str(o): round(float(e[labels == c].median()), 1) for c, o in enumerate(OBJ) if (labels == c).any()}


net = Net()
opt = torch.optim.AdamW(net.parameters(), lr=1e-3, weight_decay=1e-4)
rng = np.random.default_rng(0)
start, it, hist = time.time(), 0, []
while time.time() - start < args.minutes * 60:
    idx = torch.from_numpy(rng.choice(len(xtr), args.batch, replace=False))
    x = norm(xtr[idx])
    x = x * (1 + 0.2 * (torch.rand(len(idx), 1, 1, 1) - 0.5)) + 0.2 * (torch.rand(len(idx), 3, 1, 1) - 0.5)
    loss = loss_fn(net(x, ltr[idx]), Rtr[idx], ltr[idx])
    opt.zero_grad()
    loss.backward()
    opt.step()
    it += 1
    hist.append(loss.item())
    if it % 200 == 0:
        row = {"it": it, "min": round((time.time() - start) / 60, 1), "loss": round(float(np.mean(hist[-200:])), 4),
               "test": evaluate(net, xte, lte, Rte)}
        print(json.dumps(row), flush=True)
result = {"mode": args.mode, "size": S, "iterations": it, "train_crops": len(xtr), "test_crops": len(xte),
          "test": evaluate(net, xte, lte, Rte), "train_subset": evaluate(net, xtr[:1000], ltr[:1000], Rtr[:1000])}
print(json.dumps(result))
json.dump(result, open(args.out, "w"), indent=1)
