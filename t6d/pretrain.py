"""Backbone pretraining on the training split's visible masks, for runs without pretrained weights.

The paper (like DETR) starts from a backbone trained on ImageNet / COCO, whose tokens already
say what is where. Where no such weights can be had (this project's CPU preset), the trunk
first learns per-cell semantic segmentation at its own output
stride (32): a 1x1 convolution on the final feature map predicts, for every cell, the share
of each class (background = 0, object label + 1) among the cell's pixels, from the BOP
``mask_visib`` files. Only the trunk is kept; the head is thrown away.
"""

from __future__ import annotations

import csv
import logging
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from t6d.dataset import BopPoseDataset
from t6d.models.t6d_direct import T6DDirect

log = logging.getLogger(__name__)


def soft_cell_targets(labels: torch.Tensor, num_classes: int, size: tuple[int, int]) -> torch.Tensor:
    """labels [B, H, W] int (0 = background, 1..C) -> [B, C + 1, h, w] class shares per cell."""
    onehot = F.one_hot(labels, num_classes + 1).permute(0, 3, 1, 2).float()
    return F.adaptive_avg_pool2d(onehot, size)


def segmentation_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Cross-entropy against soft targets, averaged over cells; logits, target [B, C + 1, h, w]."""
    return -(target * F.log_softmax(logits, dim=1)).sum(1).mean()


def pretrain_backbone(model: T6DDirect, dataset: BopPoseDataset, iterations: int, batch_size: int,
                      lr: float, seed: int = 0, log_path: Path | None = None,
                      device: torch.device | str = "cpu") -> list[float]:
    """Train ``model.backbone``'s trainable parameters for ``iterations`` steps of per-cell
    segmentation (AdamW, constant ``lr``); returns the loss of every step. Batches are drawn
    from (seed, step) alone, so every DDP process that calls this gets the same weights."""
    body = model.backbone[0].body
    head = nn.Conv2d(model.backbone.num_channels, model.config.num_classes + 1, kernel_size=1).to(device)
    params = [p for p in body.parameters() if p.requires_grad] + list(head.parameters())
    optimizer = torch.optim.AdamW(params, lr=lr, weight_decay=1e-4)
    rng = np.random.default_rng([seed, 7])
    losses: list[float] = []
    writer = None
    log_file = open(log_path, "w", newline="") if log_path is not None else None
    was_training = model.training
    model.train()
    try:
        for step in range(iterations):
            tic = time.perf_counter()
            index = rng.choice(len(dataset), size=min(batch_size, len(dataset)), replace=False)
            images = torch.stack([dataset.full_image(int(i), step) for i in index]).to(device)
            labels = torch.stack([dataset.label_map(int(i)) for i in index]).to(device)
            features = body(images)
            target = soft_cell_targets(labels, model.config.num_classes, tuple(features.shape[-2:]))
            loss = segmentation_loss(head(features), target)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
            if log_file is not None:
                row = {"iteration": step + 1, "loss_seg": losses[-1], "seconds": round(time.perf_counter() - tic, 4)}
                if writer is None:
                    writer = csv.DictWriter(log_file, fieldnames=list(row))
                    writer.writeheader()
                writer.writerow(row)
            if (step + 1) % 100 == 0:
                log.info("backbone pretraining %d/%d: loss %.4f", step + 1, iterations, np.mean(losses[-100:]))
    finally:
        if log_file is not None:
            log_file.close()
        model.train(was_training)
    return losses
