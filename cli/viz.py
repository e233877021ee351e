"""``t6d viz``: the paper's attention figures for one image.

Writes ``det_<k>_obj<id>.png`` (each detection's decoder cross-attention, with its box) and
``enc_<x>_<y>.png`` (encoder self-attention at each reference pixel, marked) into ``--out``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--image", required=True, help="an RGB image file (PNG/JPEG)")
    parser.add_argument("--out", required=True)
    parser.add_argument("--points", default="", help="encoder reference pixels 'x,y;x,y' (default: 3 on the "
                                                       "middle row, as the paper's Fig. 5)")
    parser.add_argument("--score-threshold", type=float, default=0.5)
    parser.add_argument("--device", default="cpu")


def run(args: argparse.Namespace) -> int:
    import cv2

    from t6d.attention import attention_maps, overlay
    from t6d.checkpoint import load_model
    from t6d.errors import T6DError

    bgr = cv2.imread(args.image, cv2.IMREAD_COLOR)
    if bgr is None:
        print(f"t6d viz: {args.image}: cannot read image", file=sys.stderr)
        return 2
    image = bgr[..., ::-1].copy()
    H, W = image.shape[:2]
    try:
        points = [tuple(float(v) for v in p.split(",")) for p in args.points.split(";") if p] or \
                 [(W * f, H / 2) for f in (0.25, 0.5, 0.75)]
    except ValueError:
        print(f"t6d viz: --points must read 'x,y;x,y', found {args.points!r}", file=sys.stderr)
        return 2
    try:
        model = load_model(args.checkpoint, device=args.device)
    except T6DError as e:
        print(f"t6d viz: {e}", file=sys.stderr)
        return 2
    detections, decoder, encoder = attention_maps(model, image, points, args.score_threshold)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for k, (det, att) in enumerate(zip(detections, decoder)):
        picture = overlay(image, att)
        x0, y0, x1, y1 = (int(round(v)) for v in det.box_xyxy)
        cv2.rectangle(picture, (x0, y0), (x1, y1), (255, 255, 255), 2)
        cv2.imwrite(str(out / f"det_{k}_obj{det.obj_id}.png"), picture[..., ::-1])
    for (x, y), att in zip(points, encoder):
        picture = overlay(image, att)
        cv2.circle(picture, (int(x), int(y)), 6, (255, 255, 255), 2)
        cv2.imwrite(str(out / f"enc_{int(x)}_{int(y)}.png"), picture[..., ::-1])
    if len(encoder) == 0 and points:
        print("t6d viz: the model has no encoder layers: no encoder self-attention maps")
    print(f"{len(detections)} detections, {len(encoder)} encoder reference pixels: PNGs in {out}")
    return 0
