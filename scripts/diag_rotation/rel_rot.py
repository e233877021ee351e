"""Relative rotations R_gt^T R_est (object frame) and R_est R_gt^T (camera frame) per object."""
import os as _os
import sys as _sys

# Import this worktree's t6d / sim (the venv's editable install points at another checkout).
_sys.path.insert(0, _os.path.dirname(_os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))))  # the repository

import sys
import numpy as np, torch
torch.set_num_threads(1)
from scipy.spatial.transform import Rotation
from t6d.checkpoint import load_model
from t6d.dataset import BopPoseDataset
from t6d.evaluate import ground_truth, predict_dataset
from t6d.pose_table import select_posecnn
ckpt, data, split = sys.argv[1:4]
model = load_model(ckpt)
ds = BopPoseDataset(data, split, model.config.obj_ids, 0.0, tuple(model.config.input_size))
est, _ = predict_dataset(model, ds, score_threshold=0.0)
for gt, e in select_posecnn(ground_truth(ds), est):
    if e is None:  # no detection of the class in this image: nothing to compare
        continue
    Rg, Re = gt.T_cam_obj.R, e.T_cam_obj.R
    ro = Rotation.from_matrix(Rg.T @ Re).as_rotvec(degrees=True)
    rc = Rotation.from_matrix(Re @ Rg.T).as_rotvec(degrees=True)
    # which model axis points 'up' (against camera y) in the gt and in the estimate
    print(f"{gt.obj_id:2d} s{gt.scene_id} i{gt.im_id} score {e.score:.2f} obj-frame rotvec {np.round(ro).astype(int)} "
          f"|{np.linalg.norm(ro):5.1f}| cam-frame {np.round(rc).astype(int)}  "
          f"gt z-axis(cam) {np.round(Rg[:, 2], 2)} est z-axis {np.round(Re[:, 2], 2)}")
