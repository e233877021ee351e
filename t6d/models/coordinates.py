"""A training-only auxiliary task: dense object coordinates from the feature map the decoder reads.

Not in the paper. T6D-Direct starts from DETR's COCO weights, whose features already tell
shapes apart; this project's CPU preset trains its ResNet from scratch on a few thousand images,
and there the one rotation per object that the pose loss sends back barely shapes the trunk
(docs/issue21_rotation_diagnosis.md: the rotations collapse to a mean per class). This head
asks every cell of the projected feature map for the model-frame point seen in each of its
(stride/4)^2 sub-cells, normalised to the object's bounding box (NOCS, as GDR-Net's and CDPN's
dense coordinates), so the features must carry the object's orientation where it is seen.
The head is thrown away after training (as :mod:`t6d.pretrain`'s): the network that estimates
poses is the paper's.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn


class CoordinateHead(nn.Module):
    """memory [B, d, h, w] (stride ``stride`` px of the network's input) -> [B, 3, H/4, W/4] in [0, 1].

    A 3x3 convolution and ReLU, then a 1x1 convolution to 3 x r^2 channels rearranged into an
    r-times finer map (pixel shuffle, r = stride / 4): each cell predicts its own sub-cells."""

    def __init__(self, d_model: int, stride: int, hidden_dim: int | None = None):
        super().__init__()
        if stride % 4:
            raise ValueError(f"the feature stride must be a multiple of 4, found {stride}")
        self.upscale = stride // 4
        hidden = hidden_dim or d_model
        self.conv = nn.Conv2d(d_model, hidden, kernel_size=3, padding=1)
        self.out = nn.Conv2d(hidden, 3 * self.upscale ** 2, kernel_size=1)

    def forward(self, memory: Tensor, size: tuple[int, int]) -> Tensor:
        """``size``: (H/4, W/4) of the targets. The feature map covers the input padded up to a
        multiple of the stride, so the finer map is cut at its bottom and right edges."""
        x = F.pixel_shuffle(self.out(F.relu(self.conv(memory))), self.upscale)
        h, w = size
        if x.shape[-2] < h or x.shape[-1] < w:
            raise ValueError(f"a {tuple(memory.shape[-2:])} feature map at stride {4 * self.upscale} gives "
                             f"{tuple(x.shape[-2:])} cells, fewer than the targets' {size}")
        return x[..., :h, :w].sigmoid()


def coordinate_loss(pred: Tensor, target: Tensor, num_images: float) -> Tensor:
    """Mean L1 distance of the normalised coordinates over each image's weighted cells, summed
    over images and divided by ``num_images`` (the global batch's, so that micro-batches and
    processes add up to the loss of the whole batch). pred [B, 3, h, w]; target [B, 4, h, w]
    (coordinates and weight, ``BopPoseDataset.object_coordinates``). Images without a weighted
    cell add 0."""
    weight = target[:, 3:]
    per_image = ((pred - target[:, :3]).abs() * weight).sum((1, 2, 3)) / (3 * weight.sum((1, 2, 3))).clamp(min=1.0)
    return per_image.sum() / num_images


class WithCoordinates(nn.Module):
    """The model and its coordinate head as one module (what DDP wraps while training):
    forward(images) -> (the model's T6DOutput, coordinates [B, 3, H/4, W/4])."""

    def __init__(self, model: nn.Module, head: CoordinateHead):
        super().__init__()
        self.model, self.head = model, head

    def forward(self, images: Tensor) -> tuple[object, Tensor]:
        out = self.model(images)
        h, w = images.shape[-2:]
        return out, self.head(out.memory, (h // 4, w // 4))
