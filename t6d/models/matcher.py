"""Bipartite matching of predictions to ground truth, after DETR's ``models/matcher.py``.

Object cost (the paper's L_match_object, DETR's): ``-p(c) + 5 L1(box) - 2 GIoU(box)``;
with ``pose_cost=True`` the paper's L_match_pose adds the angular distance of rotations [rad]
and the L2 distance of translations [m]. Solved per image with scipy's linear_sum_assignment.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from scipy.optimize import linear_sum_assignment
from torch import Tensor, nn

from t6d.box_ops import box_cxcywh_to_xyxy, generalized_box_iou
from t6d.models.t6d_direct import T6DOutput


@dataclass
class Target:
    """Ground truth of one image. labels [M] (class labels, 0-based); boxes [M, 4] cxcywh in
    [0, 1]; rotation [M, 3, 3] R_cam_obj; translation [M, 3] t_cam_obj [m]; coords: None, or
    the image's dense object coordinates [4, H/4, W/4] for the training-only coordinate loss
    (``t6d.dataset.BopPoseDataset.object_coordinates``)."""

    labels: Tensor
    boxes: Tensor
    rotation: Tensor
    translation: Tensor
    coords: Tensor | None = None

    def to(self, device) -> Target:
        return Target(*(x.to(device) for x in (self.labels, self.boxes, self.rotation, self.translation)),
                      None if self.coords is None else self.coords.to(device))


class HungarianMatcher(nn.Module):
    def __init__(self, cost_class: float = 1.0, cost_bbox: float = 5.0, cost_giou: float = 2.0,
                 pose_cost: bool = False, cost_rotation: float = 1.0, cost_translation: float = 1.0):
        super().__init__()
        if cost_class == 0 and cost_bbox == 0 and cost_giou == 0 and not pose_cost:
            raise ValueError("all matching costs are 0")
        self.cost_class, self.cost_bbox, self.cost_giou = cost_class, cost_bbox, cost_giou
        self.pose_cost = pose_cost
        self.cost_rotation, self.cost_translation = cost_rotation, cost_translation

    def cost_matrices(self, outputs: T6DOutput, targets: list[Target]) -> list[Tensor]:
        """Per image the [N, M_b] cost of assigning each query to each ground-truth object."""
        bs, num_queries = outputs.logits.shape[:2]
        out_prob = outputs.logits.flatten(0, 1).softmax(-1)  # [B * N, C + 1]
        out_bbox = outputs.boxes.flatten(0, 1)  # [B * N, 4]
        tgt_ids = torch.cat([t.labels for t in targets])
        tgt_bbox = torch.cat([t.boxes for t in targets])
        if tgt_ids.numel() == 0:
            return [out_prob.new_zeros(num_queries, 0) for _ in targets]
        cost = (-self.cost_class * out_prob[:, tgt_ids]
                + self.cost_bbox * torch.cdist(out_bbox, tgt_bbox, p=1)
                - self.cost_giou * generalized_box_iou(box_cxcywh_to_xyxy(out_bbox), box_cxcywh_to_xyxy(tgt_bbox)))
        if self.pose_cost:
            out_R = outputs.rotation.flatten(0, 1)  # [B * N, 3, 3]
            tgt_R = torch.cat([t.rotation for t in targets])  # [M, 3, 3]
            # Angle of R_out^T R_tgt for all pairs, from the trace of the product.
            trace = torch.einsum("nji,mji->nm", out_R, tgt_R)
            # Guard: clamp the cosine into [-1, 1] against rounding before acos.
            angle = torch.acos(((trace - 1) / 2).clamp(-1.0, 1.0))
            dist = torch.cdist(outputs.translation.flatten(0, 1), torch.cat([t.translation for t in targets]))
            cost = cost + self.cost_rotation * angle + self.cost_translation * dist
        cost = cost.view(bs, num_queries, -1)
        sizes = [len(t.labels) for t in targets]
        return [c[i] for i, c in enumerate(cost.split(sizes, -1))]

    @torch.no_grad()
    def forward(self, outputs: T6DOutput, targets: list[Target]) -> list[tuple[Tensor, Tensor]]:
        """Per image (query indices, target indices), each of length min(N, M_b)."""
        matches = []
        for c in self.cost_matrices(outputs, targets):
            i, j = linear_sum_assignment(c.detach().cpu().numpy())
            matches.append((torch.as_tensor(i, dtype=torch.int64), torch.as_tensor(j, dtype=torch.int64)))
        return matches
