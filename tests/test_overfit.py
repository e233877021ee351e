"""A small T6D-Direct memorises a handful of synthetic images: the loss falls at least 10x."""

import numpy as np
import pytest
import torch

from t6d.models import build_model
from t6d.models.criterion import build_criterion

from model_helpers import object_models, random_target, tiny_config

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
