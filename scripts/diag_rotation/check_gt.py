"""Check that the ground-truth (R, t) and K of a generated BOP dataset reproduce the rendered masks,
and that the rotation target the criterion sees is that ground truth.

usage: python check_gt.py DATA [N_IMAGES]
"""
import os as _os
import sys as _sys

# Import this worktree's t6d / sim (the venv's editable install points at another checkout).
_sys.path.insert(0, _os.path.dirname(_os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))))  # the repository

import sys

import cv2
import numpy as np
import torch

torch.set_num_threads(1)

from sim.bop import BopDataset
from sim.objects import ObjectLibrary
from t6d.dataset import BopPoseDataset
from t6d.models.criterion import build_criterion
from t6d.models.t6d_direct import T6DOutput
from t6d.object_models import ObjectModels

data = sys.argv[1]
n_images = int(sys.argv[2]) if len(sys.argv) > 2 else 12
bop = BopDataset(data, "train_synt")
lib = ObjectLibrary.load(data)  # the dataset's own models/ (what training uses)
cam = bop.camera()


def silhouette(obj, R, t, K, h, w):
    v = np.asarray(obj.mesh.vertices) @ R.T + t
    uv = np.stack([K[0, 0] * v[:, 0] / v[:, 2] + K[0, 2], K[1, 1] * v[:, 1] / v[:, 2] + K[1, 2]], 1)
    img = np.zeros((h, w), np.uint8)
    tri = np.round(uv[np.asarray(obj.mesh.faces)] * 16).astype(np.int32)  # 4 fractional bits
    for f in tri:
        cv2.fillConvexPoly(img, f, 1, lineType=cv2.LINE_8, shift=4)
    return img.astype(bool)


ious, ious_T, ious_tr = [], [], []
count = 0
for image in bop:
    for gt in image.objects:
        full = gt.mask()
        R, t = gt.T_cam_obj.R, gt.T_cam_obj.t
        obj = lib.by_id(gt.obj_id)
        sil = silhouette(obj, R, t, image.K, cam.height, cam.width)
        iou = (sil & full).sum() / max((sil | full).sum(), 1)
        silT = silhouette(obj, R.T, t, image.K, cam.height, cam.width)  # a transposed R, for contrast
        iouT = (silT & full).sum() / max((silT | full).sum(), 1)
        ious.append(iou)
        ious_T.append(iouT)
        if count < n_images:
            print(f"scene {image.scene_id} im {image.im_id} obj {gt.obj_id:2d}: IoU(projected mesh, mask) = {iou:.3f}"
                  f"  (with R^T instead: {iouT:.3f}); mask px {full.sum()}, t = {np.round(t, 3)}")
        count += 1
print(f"{len(ious)} objects: IoU median {np.median(ious):.3f}, min {np.min(ious):.3f};"
      f" with R^T: median {np.median(ious_T):.3f}")

# The rotation target the criterion receives.
obj_ids = tuple(lib.obj_ids)
ds = BopPoseDataset(data, "train_synt", obj_ids, 0.1, (120, 160), None)
models = ObjectModels.from_library(lib.subset(obj_ids))
crit = build_criterion(models)
max_dev = 0.0
for k in range(len(ds)):
    x, target, (scene_id, im_id) = ds[k]
    img = bop.image(scene_id, im_id)
    gts = [g for g in img.objects if g.obj_id in obj_ids and (g.visib_fract or 1) >= 0.1]
    for j, g in enumerate(gts):
        assert obj_ids[int(target.labels[j])] == g.obj_id
        max_dev = max(max_dev, float(np.abs(target.rotation[j].numpy() - g.T_cam_obj.R).max()),
                      float(np.abs(target.translation[j].numpy() - g.T_cam_obj.t).max()))
print(f"dataset targets vs scene_gt.json: max |difference| of R, t entries {max_dev:.2e}")

# Feed the ground truth as the prediction (20 queries, the object in query 7): every pose loss must be 0,
# and the criterion's matched R must be the target's.
x, target, _ = ds[0]
N, C = 20, len(obj_ids)
logits = torch.full((1, N, C + 1), -10.0)
logits[0, :, -1] = 10.0
q = 7
logits[0, q, int(target.labels[0])] = 20.0
boxes = torch.full((1, N, 4), 0.5)
boxes[0, q] = target.boxes[0]
trans = torch.zeros(1, N, 3)
trans[0, q] = target.translation[0]
rot = torch.eye(3).repeat(1, N, 1, 1)
rot[0, q] = target.rotation[0]
out = T6DOutput(logits, boxes, trans, rot, torch.zeros(1, N, 6))
losses = crit(out, [target])
print("criterion at the ground truth:", {k: round(float(v), 6) for k, v in losses.items()})
R = target.rotation[0]
for name, Rhat in (("R^T", R.T), ("R about z by 90 deg", R @ torch.tensor([[0., -1, 0], [1, 0, 0], [0, 0, 1]]))):
    rot2 = rot.clone()
    rot2[0, q] = Rhat
    l = crit(T6DOutput(logits, boxes, trans, rot2, torch.zeros(1, N, 6)), [target])
    print(f"criterion loss_rot with {name}: {float(l['loss_rot']):.4f} m")
