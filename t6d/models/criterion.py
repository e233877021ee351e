"""The Hungarian loss of T6D-Direct, after DETR's ``SetCriterion`` (models/detr.py).

For the matched pairs (the matcher's assignment) and every decoder layer (auxiliary losses):
- ``loss_ce``: negative log-likelihood of the classes, "no object" weighted by ``eos_coef``
  (0.4 in the paper; DETR uses 0.1), averaged over all queries;
- ``loss_bbox`` (L1) and ``loss_giou`` (1 - GIoU) of the normalised cxcywh boxes;
- the pose loss, by ``pose_loss``:
  * ``"disentangled"`` (the paper's default, after GDR-Net): ``loss_rot`` = mean over model
    points x of ||R x - R^ x||, for symmetric objects the ShapeMatch form
    mean_x1 min_x2 ||R x1 - R^ x2|| (PoseCNN); ``loss_trans`` = ||t - t^|| [m];
  * ``"point_matching"`` (ablation row 1): ``loss_pm`` = PLoss mean ||(R x + t) - (R^ x + t^)||,
    SLoss mean_x1 min_x2 ||(R x1 + t) - (R^ x2 + t^)|| for symmetric objects (l2 norm, as in
    DeepIM / PoseCNN, unsquared);
  * ``"ploss"`` (ablation row 5): PLoss for every object, symmetric or not.
Optional, not in the paper (``weight_rot6d`` > 0): ``loss_rot6d`` = ||a - r||^2, the rotation
head's raw 6D output a (before Gram-Schmidt) against the first two columns r of the true rotation
(in the head's frame, egocentric or allocentric), for objects that are not symmetric. The point
distance of a rotation turned 180 deg about an axis is at its maximum there, so its gradient
vanishes exactly where a network that always answers one side of an object is wrong
(docs/issue21_rotation_diagnosis.md §14); the squared distance in the 6D space pulls hardest there.
Optional, not in the paper (``weight_depth`` > 0): ``loss_depth`` = |z^ - z| / z, the matched
objects' relative error of the depth (the translation's z, along the optical axis; unitless), for
every object. ``loss_trans`` spends one gradient on a 3D distance in metres, which the depth shares
with the position across the ray; this term pulls the depth alone, weighs a relative error the
same at 0.5 m as at 1 m, and is the same in a zoomed crop's virtual camera (which scales the depth)
as in the full image's (docs/issue21_rotation_diagnosis.md §17).
Box and pose terms are summed over matched objects and divided by the number of ground-truth
objects in the batch (across processes under torch.distributed), as DETR does.
Weights: ce 1, bbox 5 (beta), giou 2 (alpha), every pose term lambda_pose = 0.05.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch import Tensor, nn

from t6d.box_ops import box_cxcywh_to_xyxy, generalized_box_iou
from t6d.models.config import ROTATION_FRAMES
from t6d.models.matcher import HungarianMatcher, Target
from t6d.models.t6d_direct import T6DOutput
from t6d.object_models import ObjectModels
from t6d.rotation import egocentric_to_allocentric, matrix_to_rotation_6d

POSE_LOSSES = ("disentangled", "point_matching", "ploss")


def point_distance(points: Tensor, R_a: Tensor, t_a: Tensor | None, R_b: Tensor, t_b: Tensor | None) -> Tensor:
    """Mean over points of ||(R_a x + t_a) - (R_b x + t_b)||: points [K, P, 3], R [K, 3, 3],
    t [K, 3] or None (rotation only) -> [K]."""
    a = points @ R_a.transpose(-1, -2)
    b = points @ R_b.transpose(-1, -2)
    if t_a is not None:
        a, b = a + t_a[:, None], b + t_b[:, None]
    return (a - b).norm(dim=-1).mean(-1)


def symmetric_point_distance(points: Tensor, R_a: Tensor, t_a: Tensor | None, R_b: Tensor, t_b: Tensor | None,
                             chunk: int = 16) -> Tensor:
    """ShapeMatch: mean over x1 of min over x2 of ||(R_a x1 + t_a) - (R_b x2 + t_b)|| -> [K].

    Computed in chunks of ``chunk`` objects, each a [chunk, P, P] distance matrix."""
    out = []
    for s in range(0, points.shape[0], chunk):
        sl = slice(s, s + chunk)
        a = points[sl] @ R_a[sl].transpose(-1, -2)
        b = points[sl] @ R_b[sl].transpose(-1, -2)
        if t_a is not None:
            # Shift only one side by the difference: the same distances, but coordinates of
            # object size keep cdist's float32 matrix-product form precise.
            a = a + (t_a[sl] - t_b[sl])[:, None]
        out.append(torch.cdist(a, b).min(-1).values.mean(-1))
    return torch.cat(out) if out else points.new_zeros(0)


@dataclass(frozen=True)
class LossNormalizers:
    """Denominators of the batch's losses. ``num_boxes``: ground-truth objects (box and pose
    terms); ``ce_weight``: the class-weighted count of queries (the NLL's weighted mean).
    Computed over a whole batch, they let micro-batches (gradient accumulation) and processes
    (DDP) add up to exactly the loss of the full batch."""

    num_boxes: float
    ce_weight: float
    num_images: float = 1.0  # images of the batch (per-image terms: the coordinate loss)


class SetCriterion(nn.Module):
    def __init__(self, object_models: ObjectModels, matcher: HungarianMatcher, eos_coef: float = 0.4,
                 pose_loss: str = "disentangled", weight_ce: float = 1.0, weight_bbox: float = 5.0,
                 weight_giou: float = 2.0, weight_pose: float = 0.05, weight_rot: float | None = None,
                 weight_trans: float | None = None, weight_rot6d: float = 0.0, rotation_frame: str = "egocentric",
                 weight_depth: float = 0.0):
        """``weight_pose`` weighs every pose term; ``weight_rot`` / ``weight_trans`` (None: it)
        weigh ``loss_rot`` / ``loss_trans`` of the disentangled loss on their own;
        ``weight_rot6d`` > 0 adds ``loss_rot6d`` on the raw 6D output, whose targets are in the
        model's ``rotation_frame``; ``weight_depth`` > 0 adds ``loss_depth``, the relative depth error."""
        super().__init__()
        if pose_loss not in POSE_LOSSES:
            raise ValueError(f"pose_loss must be one of {POSE_LOSSES}, found {pose_loss!r}")
        self.num_classes = len(object_models)
        self.matcher = matcher
        self.pose_loss = pose_loss
        self.register_buffer("points", object_models.points.clone())  # [C, P, 3] m
        self.register_buffer("symmetric", object_models.symmetric.clone())  # [C]
        empty_weight = torch.ones(self.num_classes + 1)
        empty_weight[-1] = eos_coef
        self.register_buffer("empty_weight", empty_weight)
        pose_terms = ("loss_rot", "loss_trans") if pose_loss == "disentangled" else ("loss_pm",)
        self.weight_dict = {"loss_ce": weight_ce, "loss_bbox": weight_bbox, "loss_giou": weight_giou,
                            **{k: weight_pose for k in pose_terms}}
        for term, weight in (("loss_rot", weight_rot), ("loss_trans", weight_trans)):
            if weight is None:
                continue
            if term not in self.weight_dict:
                raise ValueError(f"{term} has no weight to set with the {pose_loss!r} pose loss")
            if not weight >= 0:
                raise ValueError(f"the weight of {term} must be >= 0, found {weight}")
            self.weight_dict[term] = float(weight)
        for term, weight in (("loss_rot6d", weight_rot6d), ("loss_depth", weight_depth)):  # optional: 0 = off
            if not weight >= 0:
                raise ValueError(f"the weight of {term} must be >= 0, found {weight}")
            if weight:
                self.weight_dict[term] = float(weight)
        if rotation_frame not in ROTATION_FRAMES:
            raise ValueError(f"rotation_frame must be one of {ROTATION_FRAMES}, found {rotation_frame!r}")
        self.rotation_frame = rotation_frame

    def forward(self, outputs: T6DOutput, targets: list[Target],
                normalizers: LossNormalizers | None = None) -> dict[str, Tensor]:
        """Unweighted loss terms; auxiliary layers' terms carry the suffix ``_{layer}``.

        Without ``normalizers``, DETR's: box terms over the number of objects averaged across
        processes, the NLL a weighted mean over this batch's queries."""
        if normalizers is None:
            normalizers = LossNormalizers(self._num_boxes(targets, outputs.logits.device),
                                          self.normalizers(targets, outputs.logits.shape[1]).ce_weight, len(targets))
        losses = self._layer_losses(outputs, targets, normalizers)
        for i, aux in enumerate(outputs.aux):
            losses.update({f"{k}_{i}": v for k, v in self._layer_losses(aux, targets, normalizers).items()})
        return losses

    def normalizers(self, targets: list[Target], num_queries: int) -> LossNormalizers:
        """The denominators of a batch made of ``targets`` (every image has ``num_queries``)."""
        return self.normalizers_from_counts([len(t.labels) for t in targets], num_queries)

    def normalizers_from_counts(self, counts: list[int], num_queries: int) -> LossNormalizers:
        """The same from the number of ground-truth objects of each image alone."""
        eos = self.empty_weight[-1].item()
        ce_weight = sum(m + eos * (num_queries - m) for m in (min(c, num_queries) for c in counts))
        return LossNormalizers(float(max(sum(counts), 1)), float(ce_weight), float(max(len(counts), 1)))

    def weighted_total(self, losses: dict[str, Tensor]) -> Tensor:
        """Sum of every term times its weight (auxiliary terms weighted as their base term)."""
        return sum(v * self.weight_dict[k.rsplit("_", 1)[0] if k[-1].isdigit() else k] for k, v in losses.items())

    def _num_boxes(self, targets: list[Target], device) -> float:
        n = torch.tensor([float(sum(len(t.labels) for t in targets))], device=device)
        if dist.is_available() and dist.is_initialized():
            dist.all_reduce(n)
            n = n / dist.get_world_size()
        return max(n.item(), 1.0)

    def _layer_losses(self, out: T6DOutput, targets: list[Target], norm: LossNormalizers) -> dict[str, Tensor]:
        indices = self.matcher(out, targets)
        batch_idx = torch.cat([torch.full_like(src, i) for i, (src, _) in enumerate(indices)])
        src_idx = torch.cat([src for src, _ in indices])
        labels = torch.cat([t.labels[j] for t, (_, j) in zip(targets, indices)])

        target_classes = torch.full(out.logits.shape[:2], self.num_classes, dtype=torch.int64, device=out.logits.device)
        target_classes[batch_idx, src_idx] = labels
        nll = F.cross_entropy(out.logits.transpose(1, 2), target_classes, self.empty_weight, reduction="sum")
        losses = {"loss_ce": nll / norm.ce_weight}
        num_boxes = norm.num_boxes

        src_boxes = out.boxes[batch_idx, src_idx]  # [K, 4]
        tgt_boxes = torch.cat([t.boxes[j] for t, (_, j) in zip(targets, indices)])
        losses["loss_bbox"] = F.l1_loss(src_boxes, tgt_boxes, reduction="none").sum() / num_boxes
        giou = torch.diag(generalized_box_iou(box_cxcywh_to_xyxy(src_boxes), box_cxcywh_to_xyxy(tgt_boxes)))
        losses["loss_giou"] = (1 - giou).sum() / num_boxes

        R_hat, t_hat = out.rotation[batch_idx, src_idx], out.translation[batch_idx, src_idx]
        R = torch.cat([t.rotation[j] for t, (_, j) in zip(targets, indices)]).to(R_hat.dtype)
        t = torch.cat([t.translation[j] for t, (_, j) in zip(targets, indices)]).to(t_hat.dtype)
        losses.update(self._pose_losses(labels, R, t, R_hat, t_hat, num_boxes))
        if "loss_rot6d" in self.weight_dict:
            losses["loss_rot6d"] = self._rot6d_loss(labels, R, t, out.rotation_6d[batch_idx, src_idx], num_boxes)
        if "loss_depth" in self.weight_dict:
            # the true depth of an annotated object is in front of the camera (> 0)
            losses["loss_depth"] = ((t_hat[:, 2] - t[:, 2]).abs() / t[:, 2]).sum() / num_boxes
        return losses

    def _rot6d_loss(self, labels: Tensor, R: Tensor, t: Tensor, d6_hat: Tensor, num_boxes: float) -> Tensor:
        """Sum over the non-symmetric matched objects of ||a - r||^2 (6D, unitless) / num_boxes; an
        allocentric head's r is the true rotation seen along the true translation's ray."""
        R_head = egocentric_to_allocentric(R, t) if self.rotation_frame == "allocentric" else R
        err = (d6_hat - matrix_to_rotation_6d(R_head).to(d6_hat.dtype)).square().sum(-1)
        return err[~self.symmetric[labels]].sum() / num_boxes

    def _pose_losses(self, labels: Tensor, R: Tensor, t: Tensor, R_hat: Tensor, t_hat: Tensor,
                     num_boxes: float) -> dict[str, Tensor]:
        points = self.points[labels].to(R_hat.dtype)  # [K, P, 3]
        sym = self.symmetric[labels] if self.pose_loss != "ploss" else torch.zeros_like(labels, dtype=torch.bool)
        coupled = self.pose_loss != "disentangled"
        ta, tb = (t, t_hat) if coupled else (None, None)
        per_object = R_hat.new_zeros(len(labels))
        plain = ~sym
        per_object[plain] = point_distance(points[plain], R[plain], _sel(ta, plain), R_hat[plain], _sel(tb, plain))
        if sym.any():
            per_object[sym] = symmetric_point_distance(points[sym], R[sym], _sel(ta, sym), R_hat[sym], _sel(tb, sym))
        if coupled:
            return {"loss_pm": per_object.sum() / num_boxes}
        return {"loss_rot": per_object.sum() / num_boxes, "loss_trans": (t - t_hat).norm(dim=-1).sum() / num_boxes}


def _sel(x: Tensor | None, mask: Tensor) -> Tensor | None:
    return None if x is None else x[mask]


def build_criterion(object_models: ObjectModels, pose_loss: str = "disentangled", pose_cost: bool = False,
                    eos_coef: float = 0.4, weight_rot: float | None = None,
                    weight_trans: float | None = None, weight_rot6d: float = 0.0,
                    rotation_frame: str = "egocentric", weight_depth: float = 0.0) -> SetCriterion:
    """The paper's criterion and matcher (object matching cost unless ``pose_cost``).
    ``weight_rot`` / ``weight_trans``: the weights of ``loss_rot`` / ``loss_trans`` (the
    disentangled pose loss, on losses in metres) instead of the paper's lambda_pose = 0.05;
    ``weight_rot6d``: of ``loss_rot6d`` (0 = off, the paper's), targets in ``rotation_frame``;
    ``weight_depth``: of ``loss_depth``, the relative depth error (0 = off, the paper's)."""
    return SetCriterion(object_models, HungarianMatcher(pose_cost=pose_cost), eos_coef=eos_coef, pose_loss=pose_loss,
                        weight_rot=weight_rot, weight_trans=weight_trans, weight_rot6d=weight_rot6d,
                        rotation_frame=rotation_frame, weight_depth=weight_depth)
