"""CPU forward latency of T6D-Direct at 480x640, batch 1 (not a test).

Prints medians and ratios, all measured in this run:
- T6D-Direct (paper config) vs. a plain DETR-R50 of the same shapes (same backbone and
  transformer, Linear class head + box MLP only), with DETR's 100 queries and with 20;
- T6D-Direct on an image with 1 object vs. 20 objects, and ``predict`` keeping 1 vs. 20
  detections (the paper: the cost does not depend on the number of objects).

    python perf/forward.py [--runs 15] [--threads 2] [--device cpu]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch
from torch import nn

from t6d.models import Backbone, Joiner, PositionEmbeddingSine, T6DConfig, Transformer, build_model
from t6d.models.t6d_direct import MLP


class PlainDETR(nn.Module):
    """DETR-R50 as published: class Linear + 3-layer box MLP on the same backbone/transformer."""

    def __init__(self, num_classes: int = 91, num_queries: int = 100):
        super().__init__()
        self.backbone = Joiner(Backbone("resnet50"), PositionEmbeddingSine(128))
        self.transformer = Transformer()
        self.input_proj = nn.Conv2d(2048, 256, 1)
        self.query_embed = nn.Embedding(num_queries, 256)
        self.class_embed = nn.Linear(256, num_classes + 1)
        self.bbox_embed = MLP(256, 256, 4, 3)

    def forward(self, images):
        mask = torch.zeros(images.shape[0], *images.shape[-2:], dtype=torch.bool, device=images.device)
        features, feature_mask, pos = self.backbone(images, mask)
        hs = self.transformer(self.input_proj(features), feature_mask, self.query_embed.weight, pos)[0]
        return self.class_embed(hs), self.bbox_embed(hs).sigmoid()


def scene_image(n_objects: int, seed: int = 0) -> np.ndarray:
    """A 480x640 uint8 image with ``n_objects`` coloured rectangles."""
    rng = np.random.default_rng(seed)
    image = np.full((480, 640, 3), 128, dtype=np.uint8)
    for _ in range(n_objects):
        x, y = rng.integers(0, 560), rng.integers(0, 400)
        image[y:y + rng.integers(30, 80), x:x + rng.integers(30, 80)] = rng.integers(0, 255, 3)
    return image


def median_ms(fns: dict, runs: int, warmup: int = 2) -> dict[str, float]:
    """Median wall time [ms] of each callable; rounds interleave them so that a busy machine
    slows every candidate alike."""
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    times = {name: [] for name in fns}
    for _ in range(runs):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            if torch.cuda.is_available():
                torch.cuda.synchronize()
            times[name].append(time.perf_counter() - start)
    return {name: 1000 * statistics.median(t) for name, t in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    dev = torch.device(args.device)

    t6d = build_model(T6DConfig()).to(dev).eval()
    detr100 = PlainDETR(num_queries=100).to(dev).eval()
    detr20 = PlainDETR(num_queries=20).to(dev).eval()
    x = t6d.normalize(torch.from_numpy(scene_image(5)).permute(2, 0, 1)[None].float().div(255).to(dev))

    one, twenty = scene_image(1, seed=1), scene_image(20, seed=2)
    with torch.inference_mode():
        top_score = t6d.predict(twenty, score_threshold=0.0)[0][0].score
        ms = median_ms({
            "T6D-Direct (N=20)": lambda: t6d(x),
            "plain DETR-R50 (N=100)": lambda: detr100(x),
            "plain DETR-R50 (N=20)": lambda: detr20(x),
            "T6D-Direct predict, image with 1 object": lambda: t6d.predict(one),
            "T6D-Direct predict, image with 20 objects": lambda: t6d.predict(twenty),
            "T6D-Direct predict keeping 1 detection": lambda: t6d.predict(twenty, score_threshold=top_score),
            "T6D-Direct predict keeping 20 detections": lambda: t6d.predict(twenty, score_threshold=0.0),
        }, args.runs)

    print(f"480x640, batch 1, {args.device}, {args.threads} threads, median of {args.runs} runs")
    for name, value in ms.items():
        print(f"  {name:45s} {value:8.1f} ms")
    print("ratios:")
    print(f"  T6D-Direct / DETR-R50 (N=100)          {ms['T6D-Direct (N=20)'] / ms['plain DETR-R50 (N=100)']:.3f}")
    print(f"  T6D-Direct / DETR-R50 (N=20)           {ms['T6D-Direct (N=20)'] / ms['plain DETR-R50 (N=20)']:.3f}")
    print(f"  20-object / 1-object image             "
          f"{ms['T6D-Direct predict, image with 20 objects'] / ms['T6D-Direct predict, image with 1 object']:.3f}")
    print(f"  20 / 1 detections kept                 "
          f"{ms['T6D-Direct predict keeping 20 detections'] / ms['T6D-Direct predict keeping 1 detection']:.3f}")


if __name__ == "__main__":
    main()
