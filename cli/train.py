"""``t6d train``: train T6D-Direct on a BOP-format dataset (the paper's recipe, or ``--preset cpu``).

Data-parallel on several processes with ``torchrun --nproc_per_node K -m cli.train ...``
(or ``torchrun ... $(which t6d) train ...``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from cli.args import non_negative_int, positive_int, writable_folder


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, help="BOP dataset root (with camera.json, models/, the splits)")
    parser.add_argument("--out", required=True, help="run folder: checkpoints, losses.csv, val.csv, model.safetensors")
    parser.add_argument("--preset", choices=["paper", "cpu"], default="paper",
                        help="paper: the paper's recipe (ResNet-50, 78K iterations, batch 32); cpu: a small model "
                             "that learns in about an hour on 2 cores")
    parser.add_argument("--config", help="JSON file of TrainConfig fields, applied over the preset")
    parser.add_argument("--train-split", help="default train_synt; several, comma-separated (train_synt,train_clutter), "
                                              "train on all their images")
    parser.add_argument("--val-split", help="held-out split to validate on")
    parser.add_argument("--val-scenes", type=non_negative_int, help="hold out this many of the last training scenes instead")
    parser.add_argument("--objects", help="comma-separated BOP object ids (default: all in the dataset)")
    parser.add_argument("--iterations", type=positive_int)
    parser.add_argument("--lr-drop", type=non_negative_int, help="iteration from which the lr is x 0.1")
    parser.add_argument("--batch-size", type=positive_int, help="global batch")
    parser.add_argument("--micro-batch", type=positive_int, help="images per forward pass (gradient accumulation)")
    parser.add_argument("--pose-loss", choices=["disentangled", "point_matching", "ploss"])
    parser.add_argument("--pose-cost", action="store_true", help="add the pose cost to the matching (ablation)")
    parser.add_argument("--allocentric", action="store_true", help="regress allocentric rotations (ablation)")
    parser.add_argument("--multi-stage", action="store_true",
                        help="train the pose heads only, the rest frozen (start from --init-model)")
    parser.add_argument("--init-detr", help="DETR checkpoint to initialise from (e.g. detr-r50-e632da11.pth)")
    parser.add_argument("--init-imagenet", help="torchvision ImageNet ResNet state dict for the backbone")
    parser.add_argument("--init-model", help="a T6D-Direct checkpoint to start from")
    parser.add_argument("--pretrain-iterations", type=non_negative_int,
                        help="first train the backbone on per-cell segmentation of the training masks for this "
                             "many iterations (no pretrained weights at hand; the cpu preset's default)")
    parser.add_argument("--workers", type=non_negative_int, help="data loader processes")
    parser.add_argument("--checkpoint-every", type=positive_int)
    parser.add_argument("--val-every", type=positive_int)
    parser.add_argument("--seed", type=non_negative_int)
    parser.add_argument("--resume", action="store_true", help="continue the run in --out exactly where it stopped")
    parser.add_argument("--device", default="cpu", help="cpu or cuda")
    parser.add_argument("--threads", type=positive_int, help="torch CPU threads")


def config_from_args(args: argparse.Namespace):
    """The TrainConfig of the command line; ``ConfigFileError`` for a bad ``--config`` file."""
    from t6d.errors import ConfigFileError
    from t6d.train import TrainConfig, cpu_config

    config = cpu_config() if args.preset == "cpu" else TrainConfig()
    if args.config:
        with open(args.config) as f:
            try:
                overrides = json.load(f)
            except json.JSONDecodeError as e:
                raise ConfigFileError(f"--config {args.config}: not valid JSON: {e}") from None
        if not isinstance(overrides, dict):
            raise ConfigFileError(f"--config {args.config}: expected a JSON object of TrainConfig fields, "
                                  f"found {type(overrides).__name__}")
        try:
            config = TrainConfig.from_dict({**config.to_dict(), **overrides})
        except (TypeError, ValueError) as e:
            raise ConfigFileError(f"--config {args.config}: {e}") from None
    fields = {"data": args.data, "train_split": args.train_split, "val_split": args.val_split,
              "val_scenes": args.val_scenes, "iterations": args.iterations, "lr_drop": args.lr_drop,
              "batch_size": args.batch_size, "micro_batch": args.micro_batch, "pose_loss": args.pose_loss,
              "init_detr": args.init_detr, "init_imagenet": args.init_imagenet, "init_model": args.init_model,
              "workers": args.workers, "checkpoint_every": args.checkpoint_every, "val_every": args.val_every,
              "seed": args.seed, "pretrain_iterations": args.pretrain_iterations}
    changes = {k: v for k, v in fields.items() if v is not None}
    if args.objects:
        changes["obj_ids"] = tuple(int(i) for i in args.objects.split(","))
    if args.pose_cost:
        changes["pose_cost"] = True
    if args.multi_stage:
        changes["multi_stage"] = True
    if args.allocentric:
        changes["model"] = {**config.model, "rotation_frame": "allocentric"}
    config = dataclasses.replace(config, **changes)
    if config.micro_batch > config.batch_size:
        config = dataclasses.replace(config, micro_batch=config.batch_size)
    return config


def run(args: argparse.Namespace) -> int:
    import logging

    import torch

    from sim.errors import SimError
    from t6d.errors import T6DError
    from t6d.train import train

    logging.basicConfig(level=logging.INFO, format="%(message)s")
    writable_folder(args.out)
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        config = config_from_args(args)
        final = train(config, args.out, device=args.device, resume=args.resume)
    except (T6DError, SimError) as e:
        print(f"t6d train: {e}", file=sys.stderr)
        return 2
    print(f"trained model: {final}")
    return 0


if __name__ == "__main__":  # torchrun -m cli.train ...
    p = argparse.ArgumentParser(prog="t6d train")
    add_arguments(p)
    sys.exit(run(p.parse_args()))
