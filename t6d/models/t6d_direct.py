"""The T6D-Direct model: DETR with translation and 6D-rotation heads (Amini et al., GCPR 2021).

Per object query the model predicts, from one decoder embedding, with four 3-layer MLPs:
- ``logits`` [B, N, C + 1]: class logits, the last class is "no object";
- ``boxes`` [B, N, 4]: (cx, cy, w, h) normalised to the image size, in [0, 1] (sigmoid);
- ``translation`` [B, N, 3]: t_cam_obj [m], camera frame, OpenCV axes (x right, y down, z fwd);
- ``rotation`` [B, N, 3, 3]: R_cam_obj (egocentric), from the 6D head by Gram-Schmidt. With
  ``rotation_frame="allocentric"`` the 6D head regresses the allocentric rotation, converted
  here to egocentric with the predicted translation's viewing ray (as GDR-Net does).
Input images are [B, 3, H, W] floats normalised with the ImageNet mean and std.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from sim.pose import Pose
from t6d.box_ops import box_cxcywh_to_xyxy
from t6d.detection import Detection
from t6d.models.backbone import Joiner
from t6d.models.config import T6DConfig
from t6d.models.transformer import Transformer
from t6d.rotation import allocentric_to_egocentric, rotation_6d_to_matrix

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass
class T6DOutput:
    """Predictions of one decoder layer; ``aux`` holds those of the earlier layers."""

    logits: Tensor  # [B, N, C + 1]
    boxes: Tensor  # [B, N, 4] cxcywh in [0, 1]
    translation: Tensor  # [B, N, 3] m, camera frame
    rotation: Tensor  # [B, N, 3, 3] egocentric R_cam_obj
    rotation_6d: Tensor  # [B, N, 6] the head's raw output (allocentric if so configured)
    aux: list[T6DOutput] = field(default_factory=list)
    # the last layer's only: the projected feature map the decoder reads, [B, d, h, w] (the
    # training-only coordinate head's input, t6d.models.coordinates)
    memory: Tensor | None = None


class MLP(nn.Module):
    """Simple multi-layer perceptron (DETR's FFN): Linear-ReLU-...-Linear."""

    def __init__(self, input_dim: int, hidden_dim: int, output_dim: int, num_layers: int):
        super().__init__()
        dims = [input_dim] + [hidden_dim] * (num_layers - 1)
        self.layers = nn.ModuleList(nn.Linear(n, k) for n, k in zip(dims, dims[1:] + [output_dim]))

    def forward(self, x: Tensor) -> Tensor:
        for i, layer in enumerate(self.layers):
            x = F.relu(layer(x)) if i < len(self.layers) - 1 else layer(x)
        return x


class T6DDirect(nn.Module):
    def __init__(self, backbone: Joiner, transformer: Transformer, config: T6DConfig):
        super().__init__()
        self.config = config
        d = transformer.d_model
        hh, nl = config.head_hidden_dim, config.head_layers
        self.backbone = backbone
        self.transformer = transformer
        self.input_proj = nn.Conv2d(backbone.num_channels, d, kernel_size=1)
        if config.input_proj_norm == "group":
            # Deformable DETR's input projection: the GroupNorm removes each channel group's mean
            # over the image, i.e. what all tokens share (keys input_proj.0.*, input_proj.1.*).
            self.input_proj = nn.Sequential(self.input_proj, nn.GroupNorm(32, d))
        self.query_embed = nn.Embedding(config.num_queries, d)
        self.class_embed = MLP(d, hh, config.num_classes + 1, config.class_head_layers)
        self.bbox_embed = MLP(d, hh, 4, nl)
        self.translation_embed = MLP(d, hh, 3, nl)
        self.rotation_embed = MLP(d, hh, 6, nl)
        self.register_buffer("pixel_mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("pixel_std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, images: Tensor, mask: Tensor | None = None) -> T6DOutput:
        """images [B, 3, H, W] normalised; mask [B, H, W] bool, True on padding (None = no padding)."""
        if mask is None:
            mask = torch.zeros(images.shape[0], *images.shape[-2:], dtype=torch.bool, device=images.device)
        features, feature_mask, pos = self.backbone(images, mask)
        memory = self.input_proj(features)
        hs = self.transformer(memory, feature_mask, self.query_embed.weight, pos)[0]
        # hs: [L_dec, B, N, d]
        logits = self.class_embed(hs)
        boxes = self.bbox_embed(hs).sigmoid()
        translation = self.translation_embed(hs)
        rotation_6d = self.rotation_embed(hs)
        rotation = rotation_6d_to_matrix(rotation_6d)  # [L_dec, B, N, 3, 3]
        if self.config.rotation_frame == "allocentric":
            rotation = allocentric_to_egocentric(rotation, translation)
        layers = [T6DOutput(*(x[i] for x in (logits, boxes, translation, rotation, rotation_6d)))
                  for i in range(hs.shape[0])]
        out = layers[-1]
        out.memory = memory
        if self.config.aux_loss:
            out.aux = layers[:-1]
        return out

    def normalize(self, images: Tensor) -> Tensor:
        """[B, 3, H, W] RGB in [0, 1] -> normalised with the ImageNet mean and std."""
        return (images - self.pixel_mean) / self.pixel_std

    @torch.inference_mode()
    def predict(self, images, score_threshold: float = 0.5) -> list[list[Detection]]:
        """Detections per image, most confident first.

        images: a uint8 [H, W, 3] RGB numpy image, a list of them (sizes may differ; padded as
        DETR's NestedTensor), or a float tensor [B, 3, H, W] RGB in [0, 1]. Resized to the
        configured ``input_size`` when one is set.
        Each Detection has the BOP obj_id, score = max class probability (no-object excluded),
        box_xyxy in pixels, and T_cam_obj (R 3x3, t in m, OpenCV camera frame).
        """
        x, mask, sizes = self.prepare(images)
        return self.postprocess(self(x, mask), sizes, score_threshold)

    def prepare(self, images) -> tuple[Tensor, Tensor, list[tuple[int, int]]]:
        """``predict``'s input -> (normalised batch [B, 3, H, W] at ``input_size`` if set, padding
        mask [B, H, W], each image's original (H, W) [px])."""
        batch, mask, sizes = self._batch(images)
        if self.config.input_size and tuple(batch.shape[-2:]) != self.config.input_size:
            # Boxes are normalised per image, so they map back to the original pixels as they are.
            batch = F.interpolate(batch, size=self.config.input_size, mode="bilinear", antialias=True, align_corners=False)
            mask = F.interpolate(mask[:, None].float(), size=self.config.input_size)[:, 0] > 0.5
        return self.normalize(batch), mask, sizes

    @torch.no_grad()
    def postprocess(self, out: T6DOutput, sizes: list[tuple[int, int]], score_threshold: float = 0.5) -> list[list[Detection]]:
        """Model outputs -> per image Detections, most confident first; ``sizes`` are the images'
        (H, W) [px] that the normalised boxes are scaled to."""
        probs = out.logits.softmax(-1)[..., :-1]  # [B, N, C]
        scores, labels = probs.max(-1)
        obj_ids = self.config.obj_ids
        results = []
        for b, (h, w) in enumerate(sizes):
            scale = torch.tensor([w, h, w, h], dtype=out.boxes.dtype, device=out.boxes.device)
            boxes = (box_cxcywh_to_xyxy(out.boxes[b]) * scale).cpu().numpy()
            keep = (scores[b] >= score_threshold).nonzero().flatten()
            keep = keep[scores[b, keep].argsort(descending=True)].cpu().numpy()
            R = out.rotation[b].double().cpu().numpy()
            t = out.translation[b].double().cpu().numpy()
            s, lab = scores[b].cpu().numpy(), labels[b].cpu().numpy()
            results.append([Detection(obj_ids[int(lab[q])], float(s[q]), Pose(R[q], t[q]), boxes[q]) for q in keep])
        return results

    def _batch(self, images) -> tuple[Tensor, Tensor, list[tuple[int, int]]]:
        device = self.pixel_mean.device
        if isinstance(images, Tensor):
            if images.dim() != 4 or images.shape[1] != 3 or not images.is_floating_point():
                raise ValueError(f"expected a float tensor [B, 3, H, W] in [0, 1], found {images.dtype} {tuple(images.shape)}")
            b, _, h, w = images.shape
            return images.to(device), torch.zeros(b, h, w, dtype=torch.bool, device=device), [(h, w)] * b
        if isinstance(images, np.ndarray):
            images = [images]
        arrays = [np.asarray(im) for im in images]
        for im in arrays:
            if im.dtype != np.uint8 or im.ndim != 3 or im.shape[2] != 3:
                raise ValueError(f"expected uint8 RGB images [H, W, 3], found {im.dtype} {im.shape}")
        sizes = [im.shape[:2] for im in arrays]
        H, W = max(s[0] for s in sizes), max(s[1] for s in sizes)
        batch = torch.zeros(len(arrays), 3, H, W, device=device)
        mask = torch.ones(len(arrays), H, W, dtype=torch.bool, device=device)
        for i, im in enumerate(arrays):
            h, w = im.shape[:2]
            batch[i, :, :h, :w] = torch.from_numpy(im).to(device).permute(2, 0, 1).float() / 255.0
            mask[i, :h, :w] = False
        return batch, mask, sizes
