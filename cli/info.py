"""``t6d info``: build the T6D-Direct model from a configuration and report its size and speed."""

from __future__ import annotations

import argparse
import json
import time

from cli.args import positive_int


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backbone", default="resnet50", choices=["resnet18", "resnet34", "resnet50"])
    parser.add_argument("--num-classes", type=positive_int, default=21, help="object classes, without 'no object'")
    parser.add_argument("--height", type=positive_int, default=480, help="input height for the timed forward [px]")
    parser.add_argument("--width", type=positive_int, default=640, help="input width for the timed forward [px]")
    parser.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    parser.add_argument("--threads", type=positive_int, default=None, help="torch CPU threads (default: torch's)")


def run(args: argparse.Namespace) -> int:
    import torch

    from t6d.models import T6DConfig, build_model

    if args.threads:
        torch.set_num_threads(args.threads)
    config = T6DConfig(backbone=args.backbone, num_classes=args.num_classes)
    model = build_model(config).to(args.device).eval()
    total = sum(p.numel() for p in model.parameters())
    trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
    image = torch.zeros(1, 3, args.height, args.width, device=args.device)
    with torch.inference_mode():
        model(image)  # warm-up
        start = time.perf_counter()
        out = model(image)
        elapsed = time.perf_counter() - start
    print(json.dumps(config.to_dict(), indent=2))
    print(f"parameters: {total:,} ({trainable:,} trainable)")
    print(f"forward {args.height}x{args.width} batch 1 on {args.device}: {elapsed * 1000:.1f} ms")
    shapes = {k: tuple(getattr(out, k).shape) for k in ("logits", "boxes", "translation", "rotation")}
    print("outputs: " + ", ".join(f"{k} {s}" for k, s in shapes.items()))
    return 0
