"""Attention maps as in the paper's Figs. 4-5.

- Decoder cross-attention of each detection's object query over the image (last decoder
  layer, averaged over heads): where the query looked to predict its object.
- Encoder self-attention at reference pixels (last encoder layer): what a pixel attends to.
Maps are [h, w] over the feature grid (H/32 x W/32), each normalised to [0, 1].
"""

from __future__ import annotations

import numpy as np
import torch

from t6d.detection import Detection
from t6d.models.t6d_direct import T6DDirect


@torch.inference_mode()
def attention_maps(model: T6DDirect, image: np.ndarray, reference_px: list[tuple[float, float]] = (),
                   score_threshold: float = 0.5) -> tuple[list[Detection], np.ndarray, np.ndarray]:
    """image: uint8 [H, W, 3] RGB; reference_px: (x, y) pixels for the encoder maps.

    Returns (detections, decoder maps [D, h, w], encoder maps [len(reference_px), h, w]); a
    model without encoder layers has no encoder maps ([0, h, w]).
    """
    model.eval()
    decoder_layer = model.transformer.decoder.layers[-1]
    layers = [decoder_layer] + list(model.transformer.encoder.layers[-1:])
    for layer in layers:
        layer.keep_attention = True
    feature_size = []
    hook = model.backbone[0].register_forward_hook(lambda _m, _i, o: feature_size.append(o[0].shape[-2:]))
    try:
        x, mask, sizes = model.prepare(image)
        out = model(x, mask)
        h, w = feature_size[0]
        cross = decoder_layer.attention[0]  # [N, h*w]
        self_attn = layers[1].attention[0] if len(layers) > 1 else None  # [h*w, h*w]
    finally:
        hook.remove()
        for layer in layers:
            layer.keep_attention, layer.attention = False, None
    scores = out.logits.softmax(-1)[0, :, :-1].max(-1).values
    queries = (scores >= score_threshold).nonzero().flatten()
    queries = queries[scores[queries].argsort(descending=True)]
    detections = model.postprocess(out, sizes, score_threshold)[0]
    H, W = sizes[0]
    cells = [min(int(y * h / H), h - 1) * w + min(int(x_ * w / W), w - 1) for x_, y in reference_px]
    encoder = _normalise(self_attn[cells].reshape(-1, h, w)) if self_attn is not None else np.zeros((0, h, w))
    return detections, _normalise(cross[queries].reshape(-1, h, w)), encoder


def _normalise(maps: torch.Tensor) -> np.ndarray:
    maps = maps.float().cpu()
    lo = maps.flatten(1).min(1).values[:, None, None] if len(maps) else 0
    hi = maps.flatten(1).max(1).values[:, None, None] if len(maps) else 1
    return ((maps - lo) / (hi - lo).clamp_min(1e-12)).numpy()


def overlay(image: np.ndarray, attention: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """Blend a [h, w] map in [0, 1] (jet colour map, upsampled) over a uint8 [H, W, 3] image."""
    import cv2
    from matplotlib import colormaps

    H, W = image.shape[:2]
    up = cv2.resize(attention.astype(np.float32), (W, H), interpolation=cv2.INTER_LINEAR)
    heat = (colormaps["jet"](np.clip(up, 0, 1))[..., :3] * 255).astype(np.float32)
    return (alpha * heat + (1 - alpha) * image.astype(np.float32)).clip(0, 255).astype(np.uint8)
