"""A small T6D-Direct memorises a handful of synthetic images: the loss falls at least 10x; and
issue 21's diagnostic: the training path fits the rotations of a handful of rendered images."""

import csv

import numpy as np
import pytest
import torch

from t6d.models import build_model
from t6d.models.criterion import build_criterion

from t6d.train import TrainConfig, train

from conftest import TINY_BOP_OBJ_IDS
from model_helpers import TINY_MODEL, object_models, random_target, tiny_config

COLOURS = np.array([[230, 40, 40], [40, 200, 60], [50, 80, 230]], dtype=np.float32) / 255.0


def synthetic_batch(n_images=4, h=64, w=96, seed=0):
    """Images with one filled rectangle per object, drawn where its target box is."""
    images = torch.full((n_images, 3, h, w), 0.5)
    targets = []
    for i in range(n_images):
        target = random_target(2, 3, seed + i)
        for label, (cx, cy, bw, bh) in zip(target.labels.tolist(), target.boxes.tolist()):
            x0, x1 = int((cx - bw / 2) * w), int((cx + bw / 2) * w)
            y0, y1 = int((cy - bh / 2) * h), int((cy + bh / 2) * h)
            images[i, :, y0:y1, x0:x1] = torch.from_numpy(COLOURS[label])[:, None, None]
        targets.append(target)
    return images, targets


@pytest.mark.slow
def test_small_config_overfits_a_handful_of_synthetic_images():
    torch.manual_seed(0)
    model = build_model(tiny_config())
    criterion = build_criterion(object_models())
    images, targets = synthetic_batch()
    x = model.normalize(images)
    params = [{"params": [p for n, p in model.named_parameters() if p.requires_grad and not n.startswith("backbone")]},
              {"params": [p for n, p in model.named_parameters() if p.requires_grad and n.startswith("backbone")],
               "lr": 1e-4}]
    optimizer = torch.optim.AdamW(params, lr=1e-3, weight_decay=1e-4)

    def total_loss():
        return criterion.weighted_total(criterion(model(x), targets))

    with torch.no_grad():
        start = total_loss().item()
    for _ in range(150):
        loss = total_loss()
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 0.1)
        optimizer.step()
    with torch.no_grad():
        end = total_loss().item()
    print(f"loss {start:.3f} -> {end:.4f}")
    assert end < start / 10, (start, end)


def test_the_training_path_fits_the_rotations_of_a_handful_of_rendered_images(tiny_bop_dataset, tmp_path):
    """The overfit diagnostic of docs/issue21_rotation_diagnosis.md, in seconds: ``t6d.train.train``
    (the dataset's targets, the matcher, the criterion's rotation loss on the objects' model
    points) on the 6 rendered images of the tiny BOP set, every image in every batch, no
    augmentation, the rotation weighted up (``weight_rot``). ``loss_rot`` must fall: a rotation
    that cannot be fitted on a handful of images is a bug (a target in the wrong frame, labels
    paired with the wrong object's points), not a budget."""
    root, _ = tiny_bop_dataset
    config = TrainConfig(data=str(root), obj_ids=TINY_BOP_OBJ_IDS, model=dict(TINY_MODEL, backbone_norm="batch",
                         input_size=(60, 80)), iterations=80, lr_drop=80, batch_size=6, micro_batch=6, workers=0,
                         checkpoint_every=1000, val_every=0, lr=1e-3, lr_backbone=1e-3, augment=False, weight_rot=5.0,
                         weight_trans=1.0)
    train(config, tmp_path, progress=False)
    with open(tmp_path / "losses.csv") as f:
        rot = [float(row["loss_rot"]) for row in csv.DictReader(f)]
    first, last = np.mean(rot[:5]), np.mean(rot[-5:])
    print(f"loss_rot {first:.4f} -> {last:.4f} m")
    assert last < 0.5 * first, (first, last)
