"""Rotation error of a checkpoint on a BOP split, per object: plain and symmetry-aware.

usage: python rot_eval.py CHECKPOINT DATA SPLIT [SPLIT ...]

For each ground-truth object, the best-scoring detection of its class (threshold 0, so never a
miss; PoseCNN's pick). Symmetry-aware error: min over the object's geometric symmetries S (found
from its model points: rotations about the model axes, 5-deg steps, and 180-deg flips, that map
the point set onto itself) of angle(R_est, R_gt S). Also the error of the best constant rotation
per class is printed for comparison (what a network that ignores the image could reach).
"""
import os as _os
import sys as _sys

# Import this worktree's t6d / sim (the venv's editable install points at another checkout).
_sys.path.insert(0, _os.path.dirname(_os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))))  # the repository

import sys

import numpy as np
import torch

torch.set_num_threads(1)

from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from sim.objects import ObjectLibrary
from t6d.checkpoint import load_model
from t6d.dataset import BopPoseDataset
from t6d.evaluate import ground_truth, predict_dataset
from t6d.pose_table import select_posecnn


def angle_deg(Ra, Rb):
    c = (np.trace(Ra.T @ Rb) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def symmetries(points, diameter, tol=0.02, mesh=None):
    """Rotations S (about the model origin) with points S x mapping onto the surface (dense samples)."""
    if mesh is not None:
        from sim.objects import sample_model_points
        dense = sample_model_points(mesh, 0, 30000)
    else:
        dense = points
    tree = cKDTree(dense)
    cands = []
    for axis in np.eye(3):
        for k in range(72):
            cands.append(Rotation.from_rotvec(axis * np.radians(5 * k)).as_matrix())
    flips = [np.diag(d) for d in ([1, -1, -1], [-1, 1, -1], [-1, -1, 1])]
    cands += [F @ C for F in flips for C in cands[:72]]
    keep = []
    for S in cands:
        d, _ = tree.query(points @ S.T)
        if np.quantile(d, 0.99) < tol * diameter:
            keep.append(S)
    return keep


# Geometric symmetries of the five bench objects (checked on the meshes: the can's surface maps onto
# itself under any turn about its model z axis to ~2 mm -- its axis is 1.7 mm off the origin --, the
# foam brick's under 180 deg about z; the others have none). Texture breaks the can's symmetry, but
# at 120 x 160 px a can is ~15 px wide, so its turn about the axis is essentially invisible.
_RZ = lambda deg: Rotation.from_rotvec([0, 0, np.radians(deg)]).as_matrix()
MANUAL_SYMMETRIES = {4: [_RZ(k) for k in range(0, 360, 2)], 21: [np.eye(3), _RZ(180)]}


def main():
    ckpt, data, splits = sys.argv[1], sys.argv[2], sys.argv[3:]
    model = load_model(ckpt)
    lib = ObjectLibrary.load(data)
    syms = {}
    for o in lib:
        if o.obj_id in model.config.obj_ids:
            syms[o.obj_id] = MANUAL_SYMMETRIES.get(o.obj_id, [np.eye(3)])
            print(f"obj {o.obj_id:2d} {o.name}: {len(syms[o.obj_id])} geometric symmetries (1 = none)")
    for split in splits:
        ds = BopPoseDataset(data, split, model.config.obj_ids, 0.0, tuple(model.config.input_size) or None)
        per = {}
        model.eval()
        with torch.inference_mode():
            for k in range(len(ds)):
                x, target, _ = ds[k]
                out = model(x[None])
                prob = out.logits[0].softmax(-1)[:, :-1]  # [N, C]
                for j in range(len(target.labels)):
                    lab = int(target.labels[j])
                    q = int(prob[:, lab].argmax())  # the query most confident in the object's class
                    Rg = target.rotation[j].double().numpy()
                    Re = out.rotation[0, q].double().numpy()
                    obj_id = model.config.obj_ids[lab]
                    plain = angle_deg(Re, Rg)
                    sym = min(angle_deg(Re, Rg @ S) for S in syms[obj_id])
                    per.setdefault(obj_id, []).append((plain, sym, Rg, Re))
        pairs = [r for v in per.values() for r in v]
        print(f"\n{split}: {len(ds)} images, {len(pairs)} objects")
        print("obj | n | median rot err [deg] | sym-aware median | sym-aware mean | < 15 deg (sym) | "
              "best constant R: median sym err")
        allp, alls = [], []
        for obj_id in sorted(per):
            rows = per[obj_id]
            p = np.array([r[0] for r in rows]); s = np.array([r[1] for r in rows])
            allp += list(p); alls += list(s)
            # the best single rotation for this class (chordal mean of the GT rotations, a rough lower
            # bound for an image-blind predictor)
            M = sum(r[2] for r in rows)
            U, _, Vt = np.linalg.svd(M)
            Rc = U @ np.diag([1, 1, np.linalg.det(U @ Vt)]) @ Vt
            c = np.array([min(angle_deg(Rc, r[2] @ S) for S in syms[obj_id]) for r in rows])
            print(f"{obj_id:3d} | {len(rows):3d} | {np.median(p):6.1f} | {np.median(s):6.1f} | {s.mean():6.1f} | "
                  f"{100 * np.mean(s < 15):5.1f} % | {np.median(c):6.1f}")
        print(f"all | {len(allp)} | {np.median(allp):6.1f} | {np.median(alls):6.1f} | {np.mean(alls):6.1f} | "
              f"{100 * np.mean(np.array(alls) < 15):5.1f} %")


if __name__ == "__main__":
    main()
