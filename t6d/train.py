"""Training T6D-Direct as the paper does (Sec. 4.3), on BOP-format data.

The default ``TrainConfig`` is the paper's recipe: AdamW, lr 1e-4 (backbone 1e-5, as DETR),
weight decay 1e-4, batch 32, lr x 0.1 at 70K of 78K iterations, gradient clipping at norm 0.1,
auxiliary decoder losses, N = 20, lambda_pose = 0.05, the disentangled pose loss and the object
matching cost. ``cpu_config()`` is a small variant that learns on a 2-core machine.

Batches are a pure function of (seed, iteration): iteration ``i`` takes positions
``i*B .. (i+1)*B - 1`` of an endless stream of per-epoch permutations, and every image's
augmentation is seeded by (seed, epoch, index). A resumed run (model, optimiser, scheduler and
RNG states restored) therefore continues exactly, and ``torchrun`` processes each take their
slice of the same global batch; the losses are normalised over the whole global batch, so
gradient accumulation and data parallelism both reproduce single-process training.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import logging
import os
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.optim.swa_utils import AveragedModel
from torch.utils.data import DataLoader, Sampler

from t6d.checkpoint import load_detr_checkpoint, load_torchvision_resnet, save_model
from t6d.dataset import BopPoseDataset, Photometric, collate
from t6d.errors import CheckpointError, NoConfigError, T6DError
from t6d.evaluate import evaluate_model
from t6d.models import T6DConfig, T6DDirect, build_model
from t6d.models.config import dataclass_from_dict
from t6d.models.coordinates import CoordinateHead, WithCoordinates, coordinate_loss
from t6d.models.criterion import LossNormalizers, SetCriterion, build_criterion
from t6d.object_models import ObjectModels
from t6d.zoom import ZoomConfig

log = logging.getLogger(__name__)

TRAIN_STATE = "train_state.pt"  # everything --resume needs
FINAL_MODEL = "model.safetensors"  # the trained weights + config, for eval / bench
LAST_ITERATE_MODEL = "model_last_iterate.safetensors"  # beside it when ema_decay averages the weights


@dataclass(frozen=True)
class TrainConfig:
    data: str = ""  # BOP dataset root
    train_split: str = "train_synt"  # or several, comma-separated ("train_synt,train_clutter"), of ``data``
    val_split: str = ""  # a held-out split; "" holds out the last ``val_scenes`` training scenes
    val_scenes: int = 0
    obj_ids: tuple[int, ...] = ()  # classes; () = every object in the dataset's models/
    model: dict[str, Any] = field(default_factory=dict)  # T6DConfig overrides
    iterations: int = 78_000
    lr_drop: int = 70_000  # lr x 0.1 from this iteration on
    lr: float = 1e-4
    lr_backbone: float = 1e-5
    weight_decay: float = 1e-4
    batch_size: int = 32  # global batch, over every process
    micro_batch: int = 32  # per forward pass; batch_size / (micro_batch * processes) accumulation steps
    clip_max_norm: float = 0.1
    eos_coef: float = 0.4
    pose_loss: str = "disentangled"  # or "point_matching", "ploss"
    pose_cost: bool = False  # the pose term in the matching cost (ablation)
    # weights of loss_rot / loss_trans (losses in metres); None = the paper's lambda_pose 0.05.
    # docs/issue21_rotation_diagnosis.md: at 0.05 the rotation loss sends ~1/1300 of the GIoU
    # term's gradient into the trunk.
    weight_rot: float | None = None
    weight_trans: float | None = None
    # weight of the training-only dense object-coordinate loss (t6d.models.coordinates; not in the
    # paper, 0 = off): it makes a trunk trained from scratch see the object's orientation.
    weight_coords: float = 0.0
    # weight of loss_rot6d, the raw 6D rotation output against the true rotation's two columns
    # (t6d.models.criterion; not in the paper, 0 = off): it has its largest gradient where the
    # point distance has none, at a rotation turned 180 deg about an axis.
    weight_rot6d: float = 0.0
    # weight of loss_depth, the relative depth error |z^ - z| / z (t6d.models.criterion; not in the
    # paper, 0 = off): the depth alone, apart from loss_trans's 3D distance in metres.
    weight_depth: float = 0.0
    # weight averaging (not in the paper, 0 = off: the last iterate is the model): the saved
    # model.safetensors and every validation are the exponential moving average of the weights and
    # buffers over the run's iterates, weight decay^k for the one k steps old (a horizon of
    # ~1 / (1 - decay) iterations; see ``ema_update``). The last iterate is saved beside it as
    # model_last_iterate.safetensors.
    ema_decay: float = 0.0
    multi_stage: bool = False  # train only the pose heads, the rest frozen (ablation)
    init_detr: str = ""  # DETR checkpoint to start from
    init_imagenet: str = ""  # torchvision ResNet state dict for the backbone
    init_model: str = ""  # one of this model's checkpoints (e.g. the detection stage)
    # Without pretrained weights: first train the backbone on per-cell segmentation of the
    # training masks for this many iterations (t6d.pretrain; 0 = off, the paper's recipe).
    pretrain_iterations: int = 0
    pretrain_lr: float = 1e-3
    min_visib_fract: float = 0.1
    augment: bool = True
    # the zoom-in pass's training crops (t6d.dataset, t6d.zoom): this share of the training images
    # become a jittered crop around one object; zoom: ZoomConfig overrides. 0 = off (the paper's).
    zoom_probability: float = 0.0
    zoom: dict[str, Any] = field(default_factory=dict)
    workers: int = 2
    seed: int = 0
    checkpoint_every: int = 1000
    val_every: int = 1000
    val_images: int = 100  # at most this many validation images per validation
    score_threshold: float = 0.1

    @property
    def train_splits(self) -> tuple[str, ...]:
        """``train_split`` as the tuple of split names it lists."""
        splits = tuple(s.strip() for s in self.train_split.split(","))
        if not all(splits):
            raise T6DError(f"train_split {self.train_split!r}: expected split names separated by commas")
        return splits

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        return dataclass_from_dict(cls, d, tuple_fields=("obj_ids",))


def cpu_config(**overrides) -> TrainConfig:
    """A configuration that learns in about an hour on 2 CPU cores without pretrained weights:
    ResNet-18 with trainable batch norm (frozen identity statistics leave a fresh trunk without
    normalisation) and every layer trained, first pretrained for 600 iterations on per-cell
    segmentation of the training masks (:mod:`t6d.pretrain`, in place of ImageNet weights),
    no encoder and 3 decoder layers of width 128, 120x160 input, batch 8, lr 2e-4 everywhere,
    2,500 iterations (x 0.1 from 2,125): ~50 minutes on one CPU thread (``scripts/train_cpu.py``).

    Why no encoder: trained from scratch, the encoder's self-attention turned uniform within
    the first ~25 iterations and made all memory tokens the same vector (mean pairwise cosine
    0.99 after 3 layers), so every object query read the same memory and the 20 queries
    collapsed onto one image-level guess (box spread over queries 5e-4, class scores at the
    prior). Pre-norm and a GroupNorm'd input projection did not prevent it; with the decoder
    reading the backbone tokens directly the queries separate (logit spread 70x larger after
    200 iterations). With pretrained weights (``--init-detr``) use the paper's 6 + 6 layers."""
    model = dict(backbone="resnet18", backbone_norm="batch", hidden_dim=128, nheads=8, enc_layers=0, dec_layers=3,
                 dim_feedforward=512, head_hidden_dim=128, input_size=(120, 160))
    model.update(overrides.pop("model", {}))
    kw = dict(model=model, iterations=2500, lr_drop=2125, lr=2e-4, lr_backbone=2e-4, batch_size=8, micro_batch=8,
              checkpoint_every=250, val_every=500, val_images=60, workers=1, pretrain_iterations=600)
    kw.update(overrides)
    return TrainConfig(**kw)


# -- the batch stream ---------------------------------------------------------------------
class BatchStream:
    """Global batch ``i`` as a list of (dataset index, epoch), a pure function of (seed, i)."""

    def __init__(self, n_items: int, batch_size: int, seed: int):
        self.n, self.batch_size, self.seed = n_items, batch_size, seed
        self._perms: dict[int, np.ndarray] = {}

    def _perm(self, epoch: int) -> np.ndarray:
        if epoch not in self._perms:
            self._perms = {epoch: np.random.default_rng([self.seed, epoch]).permutation(self.n)}
        return self._perms[epoch]

    def batch(self, iteration: int) -> list[tuple[int, int]]:
        out = []
        for pos in range(iteration * self.batch_size, (iteration + 1) * self.batch_size):
            epoch = pos // self.n
            out.append((int(self._perm(epoch)[pos % self.n]), epoch))
        return out


class MicroBatchSampler(Sampler):
    """This process's micro-batches of global batches ``start .. stop - 1``, in order."""

    def __init__(self, stream: BatchStream, start: int, stop: int, rank: int, world: int, micro: int):
        self.stream, self.start, self.stop = stream, start, stop
        self.rank, self.world, self.micro = rank, world, micro
        self.per_rank = stream.batch_size // world

    def __iter__(self):
        for it in range(self.start, self.stop):
            share = self.stream.batch(it)[self.rank * self.per_rank:(self.rank + 1) * self.per_rank]
            for s in range(0, len(share), self.micro):
                yield share[s:s + self.micro]

    def __len__(self) -> int:
        return (self.stop - self.start) * -(-self.per_rank // self.micro)


# -- building blocks ----------------------------------------------------------------------
def param_groups(model: T6DDirect, config: TrainConfig, extra: nn.Module | None = None) -> list[dict]:
    """The backbone at ``lr_backbone``, the rest (and ``extra``'s parameters: a training-only
    head) at ``lr``."""
    trainable = [(n, p) for n, p in model.named_parameters() if p.requires_grad]
    heads = list(extra.parameters()) if extra is not None else []
    return [{"params": [p for n, p in trainable if not n.startswith("backbone")] + heads, "lr": config.lr},
            {"params": [p for n, p in trainable if n.startswith("backbone")], "lr": config.lr_backbone}]


def freeze_for_multi_stage(model: T6DDirect) -> None:
    """Second stage of the multi-stage scheme: only the translation and rotation heads train."""
    for name, p in model.named_parameters():
        p.requires_grad_(name.startswith(("translation_embed", "rotation_embed")))


def batch_normalizers(criterion: SetCriterion, dataset: BopPoseDataset, batch: list[tuple[int, int]],
                      num_queries: int) -> LossNormalizers:
    """The denominators of a whole global batch, from its annotation counts alone."""
    return criterion.normalizers_from_counts([len(dataset.items[i].labels) for i, _ in batch], num_queries)


def ema_update(decay: float):
    """``torch.optim.swa_utils.AveragedModel``'s ``multi_avg_fn`` for an exponential moving average
    normalised over the iterates seen so far: after iterates w_1 .. w_t the average is
    sum_k decay^(t-k) w_k / sum_k decay^(t-k), so neither the weights before the first step nor a
    zero start weigh on it (Adam's bias correction). Integer buffers (batch norm's counters) take the
    newest value."""

    @torch.no_grad()
    def update(averaged: list[torch.Tensor], current: list[torch.Tensor], n_averaged: torch.Tensor) -> None:
        # AveragedModel copies w_1 and then calls this with n_averaged = t - 1 for iterate w_t
        t = int(n_averaged) + 1
        share = (1 - decay) / (1 - decay**t)
        for a, c in zip(averaged, current, strict=True):
            if a.is_floating_point():
                a.lerp_(c, share)
            else:
                a.copy_(c)

    return update


def rng_state() -> dict[str, Any]:
    state = {"torch": torch.get_rng_state(), "python": random.getstate(), "numpy": np.random.get_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _atomic_save(obj: Any, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


@dataclass
class _Run:
    """What one training run holds (built by ``setup``)."""

    config: TrainConfig
    model_config: T6DConfig
    model: T6DDirect
    criterion: SetCriterion
    train_set: BopPoseDataset
    val_set: BopPoseDataset | None
    model_points: dict[int, np.ndarray]
    diameters: dict[int, float]
    coordinate_head: CoordinateHead | None = None  # the training-only dense coordinate task
    averaged: AveragedModel | None = None  # the weights' moving average (TrainConfig.ema_decay)

    @property
    def final_model(self) -> T6DDirect:
        """The model that is validated and saved: the moving average when there is one."""
        return self.averaged.module if self.averaged is not None else self.model


def setup(config: TrainConfig, device: torch.device) -> _Run:
    from sim.objects import ObjectLibrary

    if not config.data:
        raise T6DError("TrainConfig.data: no dataset folder given")
    library = ObjectLibrary.load(config.data)  # the dataset's own models/ (BOP layout)
    obj_ids = config.obj_ids or tuple(library.obj_ids)
    missing = sorted(set(obj_ids) - set(library.obj_ids))
    if missing:
        raise T6DError(f"{config.data}/models has no objects {missing}; it has {library.obj_ids}")
    library = library.subset(obj_ids)
    model_config = T6DConfig.from_dict({**config.model, "num_classes": len(obj_ids), "obj_ids": obj_ids})
    input_size = model_config.input_size or None
    augment = Photometric() if config.augment else None
    if not config.weight_coords >= 0:
        raise T6DError(f"weight_coords must be >= 0, found {config.weight_coords}")
    if not 0 <= config.ema_decay < 1:
        raise T6DError(f"TrainConfig: ema_decay must be in [0, 1) (0 = off), found {config.ema_decay}")
    # each class's model-frame bounding box, which normalises its dense coordinates
    bounds = np.stack([library.by_id(i).mesh.bounds for i in obj_ids]) if config.weight_coords else None
    zoom = ZoomConfig(**config.zoom) if config.zoom_probability else None
    train_set = BopPoseDataset(config.data, config.train_splits, obj_ids, config.min_visib_fract, input_size,
                               augment, seed=config.seed, zoom=zoom,
                               zoom_probability=config.zoom_probability, model_bounds=bounds,
                               camera_K=model_config.camera_matrix if model_config.camera_K else None)
    if not model_config.camera_K:  # the camera the model learns (t6d.camera_transfer)
        K = train_set.items[0].K
        model_config = dataclasses.replace(model_config, camera_K=(K[0, 0], K[1, 1], K[0, 2], K[1, 2]),
                                           camera_size=tuple(train_set.image_size))
    # what the zoom-in pass may ask of the model: the crops of this run, or none (t6d.models.config)
    model_config = dataclasses.replace(model_config, zoom_crops=dataclasses.asdict(zoom) if zoom else {})
    val_set = None
    if config.val_split:
        val_set = BopPoseDataset(config.data, config.val_split, obj_ids, 0.0, input_size)
    elif config.val_scenes:
        if len(config.train_splits) > 1:
            raise T6DError("val_scenes holds out scenes of one training split; give a val_split instead")
        scenes = sorted({it.scene_id for it in train_set.items})
        if config.val_scenes >= len(scenes):
            raise T6DError(f"val_scenes = {config.val_scenes} leaves no training scene of {len(scenes)}")
        held = set(scenes[-config.val_scenes:])
        val_set = BopPoseDataset(config.data, config.train_split, obj_ids, 0.0, input_size)
        val_set.items = [it for it in val_set.items if it.scene_id in held]
        train_set.items = [it for it in train_set.items if it.scene_id not in held]
    if val_set is not None and config.val_images and len(val_set.items) > config.val_images:
        step = len(val_set.items) / config.val_images
        val_set.items = [val_set.items[int(k * step)] for k in range(config.val_images)]

    torch.manual_seed(config.seed)
    model = build_model(model_config)
    for path, loader in ((config.init_imagenet, load_torchvision_resnet), (config.init_detr, load_detr_checkpoint)):
        if path:
            log.info("initialised from %s: %s", path, loader(model, path).summary())
    if config.init_model:
        from t6d.checkpoint import carry_class_rows, read_config, read_state_dict
        state = read_state_dict(config.init_model)
        try:  # one of this model's checkpoints: its classes are laid out by object id
            state = carry_class_rows(state, read_config(config.init_model).obj_ids, model)
        except NoConfigError:
            pass  # bare weights: loaded as they are, shapes checked by load_state_dict
        try:
            result = model.load_state_dict(state, strict=False)
        except RuntimeError as e:  # shape mismatches
            raise CheckpointError(f"{config.init_model}: does not fit the model ({str(e).splitlines()[-1].strip()})") from e
        if result.missing_keys or result.unexpected_keys:
            raise CheckpointError(f"{config.init_model}: does not fit the model (missing {result.missing_keys[:5]})")
    if config.multi_stage:
        freeze_for_multi_stage(model)
    # Class label i is obj_ids[i] for the model and the dataset: the criterion's registry in that order too.
    try:  # the loss's own checks (its weights, pose_loss, the frame) name the field at fault
        criterion = build_criterion(ObjectModels.from_library(library, obj_ids), config.pose_loss, config.pose_cost,
                                    config.eos_coef, config.weight_rot, config.weight_trans, config.weight_rot6d,
                                    model_config.rotation_frame, config.weight_depth)
    except ValueError as e:
        raise T6DError(f"TrainConfig: {e}") from None
    head = None
    if config.weight_coords:
        head = CoordinateHead(model_config.hidden_dim, model_config.feature_stride).to(device)
        criterion.weight_dict["loss_coords"] = float(config.weight_coords)
    model = model.to(device)
    averaged = None
    if config.ema_decay:
        averaged = AveragedModel(model, multi_avg_fn=ema_update(config.ema_decay), use_buffers=True)
    return _Run(config, model_config, model, criterion.to(device), train_set, val_set,
                {o.obj_id: o.points for o in library}, {o.obj_id: o.diameter for o in library}, head, averaged)


# -- the loop -------------------------------------------------------------------------------
def train(config: TrainConfig, out: str | os.PathLike, device: str = "cpu", resume: bool = False,
          progress: bool = True, stop_at: int | None = None) -> Path:
    """Train into ``out`` (checkpoints, ``losses.csv``, ``val.csv``, ``model.safetensors``; with
    ``ema_decay`` the latter is the weights' moving average and ``model_last_iterate.safetensors``
    the last iterate).

    ``stop_at``: leave after this iteration (with a checkpoint), as a killed run would; the
    same call with ``resume=True`` continues it.

    Under ``torchrun`` (WORLD_SIZE > 1) every process trains its share of each global batch
    with DistributedDataParallel (gloo on CPU, nccl on CUDA); only rank 0 writes files.
    Returns the path of the final model.
    """
    out = Path(out)
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    dev = torch.device(device)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo")
        if dev.type == "cuda":
            dev = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
            torch.cuda.set_device(dev)
    if config.batch_size % world:
        raise T6DError(f"batch_size {config.batch_size} does not split evenly over {world} processes")
    run = setup(config, dev)
    model, criterion = run.model, run.criterion
    if config.pretrain_iterations and not resume:
        from t6d.pretrain import pretrain_backbone

        if rank == 0:
            out.mkdir(parents=True, exist_ok=True)
        pretrain_backbone(model, run.train_set, config.pretrain_iterations, config.micro_batch, config.pretrain_lr,
                          config.seed, out / "pretrain.csv" if rank == 0 else None, dev)
    head = run.coordinate_head
    trained = WithCoordinates(model, head) if head is not None else model  # what the optimiser and DDP see
    optimizer = torch.optim.AdamW(param_groups(model, config, head), lr=config.lr, weight_decay=config.weight_decay)
    scheduler = torch.optim.lr_scheduler.MultiStepLR(optimizer, milestones=[config.lr_drop], gamma=0.1)
    start = 0
    state_path = out / TRAIN_STATE
    if resume:
        if not state_path.is_file():
            raise CheckpointError(f"{state_path}: nothing to resume from")
        state = torch.load(state_path, map_location="cpu", weights_only=False)
        if state["train_config"] != config.to_dict():
            diff = {k: (v, state["train_config"].get(k)) for k, v in config.to_dict().items()
                    if state["train_config"].get(k) != v}
            raise CheckpointError(f"{state_path}: saved with another training configuration: {diff}")
        model.load_state_dict(state["model"])
        if head is not None:
            head.load_state_dict(state["coordinate_head"])
        if run.averaged is not None:
            run.averaged.load_state_dict(state["averaged_model"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        set_rng_state(state["rng"])
        start = state["iteration"]
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        (out / "train_config.json").write_text(json.dumps(config.to_dict(), indent=2))
        for name in ("losses.csv", "val.csv"):
            _drop_rows_after(out / name, start)  # a killed run logged past its last checkpoint
    ddp = torch.nn.parallel.DistributedDataParallel(trained) if world > 1 else trained

    stream = BatchStream(len(run.train_set), config.batch_size, config.seed)
    micro_per_rank = -(-(config.batch_size // world) // config.micro_batch)
    stop = min(config.iterations, stop_at) if stop_at else config.iterations
    sampler = MicroBatchSampler(stream, start, stop, rank, world, config.micro_batch)
    # Its own generator: creating the loader must not draw from the global RNG (dropout's),
    # or a resumed run would diverge from an uninterrupted one.
    loader = iter(DataLoader(run.train_set, batch_sampler=sampler, collate_fn=collate, num_workers=config.workers,
                             generator=torch.Generator().manual_seed(config.seed)))
    log_file = writer = None
    if rank == 0:
        log_file = open(out / "losses.csv", "a", newline="")
    bar = None
    if rank == 0 and progress:
        from tqdm import tqdm
        bar = tqdm(total=config.iterations, initial=start, desc="train", unit="it", dynamic_ncols=True)
    try:
        for it in range(start, stop):
            trained.train()
            norm = batch_normalizers(criterion, run.train_set, stream.batch(it), run.model_config.num_queries)
            optimizer.zero_grad(set_to_none=True)
            totals: dict[str, float] = {}
            tic = time.perf_counter()
            for m in range(micro_per_rank):
                images, targets, _ = next(loader)
                images, targets = images.to(dev), [t.to(dev) for t in targets]
                sync = m == micro_per_rank - 1 or world == 1
                context = ddp.no_sync() if not sync else contextlib.nullcontext()
                with context:
                    if head is None:
                        losses = criterion(ddp(images), targets, norm)
                    else:
                        outputs, coords = ddp(images)
                        losses = criterion(outputs, targets, norm)
                        losses["loss_coords"] = coordinate_loss(coords, torch.stack([t.coords for t in targets]),
                                                                norm.num_images)
                    loss = criterion.weighted_total(losses)
                    # DDP averages gradients over processes; each process's loss is its share of
                    # the global batch's, so scale back to a sum.
                    (loss * world).backward()
                for k, v in losses.items():
                    totals[k] = totals.get(k, 0.0) + v.item()
                totals["loss"] = totals.get("loss", 0.0) + loss.item()
            if world > 1:
                vec = torch.tensor([totals[k] for k in sorted(totals)], dtype=torch.float64)
                dist.all_reduce(vec)
                totals = dict(zip(sorted(totals), vec.tolist()))
            if config.clip_max_norm > 0:
                torch.nn.utils.clip_grad_norm_(trained.parameters(), config.clip_max_norm)
            optimizer.step()
            scheduler.step()
            if run.averaged is not None:
                run.averaged.update_parameters(model)
            done = it + 1
            if rank == 0:
                row = {"iteration": done, "lr": optimizer.param_groups[0]["lr"],
                       "seconds": round(time.perf_counter() - tic, 4), **totals}
                if writer is None:
                    writer = csv.DictWriter(log_file, fieldnames=list(row))
                    if log_file.tell() == 0:
                        writer.writeheader()
                writer.writerow(row)
                log_file.flush()
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix({k.replace("loss_", ""): f"{totals[k]:.3f}" for k in
                                     ("loss", "loss_ce", "loss_bbox", "loss_giou") if k in totals})
                if config.val_every and done % config.val_every == 0 and run.val_set is not None:
                    validate(run, done, out)
                if done % config.checkpoint_every == 0 or done == stop:
                    _atomic_save({"model": model.state_dict(), "optimizer": optimizer.state_dict(),
                                  **({"coordinate_head": head.state_dict()} if head is not None else {}),
                                  **({"averaged_model": run.averaged.state_dict()} if run.averaged is not None else {}),
                                  "scheduler": scheduler.state_dict(), "iteration": done, "rng": rng_state(),
                                  "train_config": config.to_dict(), "model_config": run.model_config.to_dict()},
                                 state_path)
            if world > 1:
                dist.barrier()
    finally:
        if bar is not None:
            bar.close()
        if log_file is not None:
            log_file.close()
    final = out / FINAL_MODEL
    if rank == 0:
        save_model(run.final_model, final)
        if run.averaged is not None:
            save_model(model, out / LAST_ITERATE_MODEL)
    return final


def _drop_rows_after(path: Path, iteration: int) -> None:
    """Keep the header and the rows of iterations <= ``iteration`` of a CSV log."""
    if not path.is_file():
        return
    lines = path.read_text().splitlines(keepends=True)
    kept = lines[:1] + [l for l in lines[1:] if l.split(",", 1)[0].isdigit() and int(l.split(",", 1)[0]) <= iteration]
    if len(kept) != len(lines):
        path.write_text("".join(kept))


def validate(run: _Run, iteration: int, out: Path) -> dict[str, float]:
    """Evaluate the model that is saved (``run.final_model``) on the held-out images; appends a row
    to ``val.csv``."""
    result = evaluate_model(run.final_model, run.val_set, run.model_points, run.diameters, run.config.score_threshold)
    mean = result.mean
    row = {"iteration": iteration, "auc_adds": mean.auc_adds, "auc_add_s": mean.auc_add_s,
           "acc_add_s_01d": mean.acc_add_s_01d, "seconds_per_image": result.seconds_per_image}
    path = out / "val.csv"
    new = not path.is_file()
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row))
        if new:
            w.writeheader()
        w.writerow(row)
    log.info("validation at %d: AUC ADD-S %.1f, AUC ADD(-S) %.1f", iteration, 100 * mean.auc_adds, 100 * mean.auc_add_s)
    run.model.train()
    return row
