"""The network's configuration: one frozen dataclass, saved beside every checkpoint as JSON.

Defaults are the paper's (T6D-Direct, Amini et al., GCPR 2021): ResNet-50, d = 256, 8 heads,
6 + 6 layers, FFN 2048, dropout 0.1, N = 20 object queries, 3-layer heads of 256 units,
egocentric rotations. Smaller settings (ResNet-18, fewer layers) are for training on a CPU.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

BACKBONES = ("resnet18", "resnet34", "resnet50")
ROTATION_FRAMES = ("egocentric", "allocentric")


@dataclass(frozen=True)
class T6DConfig:
    num_classes: int = 21  # object classes, without "no object"
    obj_ids: tuple[int, ...] = ()  # BOP object id of each class label; empty -> 1..num_classes
    num_queries: int = 20
    backbone: str = "resnet50"
    train_backbone: bool = True  # layer2-4 trainable (stem and layer1 always frozen, as DETR)
    backbone_norm: str = "frozen"  # FrozenBatchNorm2d (DETR, pretrained backbones) or "batch" (from scratch)
    # DETR's DC5 (--dilation): layer4 dilated instead of strided, a stride-16 feature map (4x the
    # tokens), the same parameters, so a checkpoint of either setting loads into the other
    dilation: bool = False
    hidden_dim: int = 256
    nheads: int = 8
    enc_layers: int = 6
    dec_layers: int = 6
    dim_feedforward: int = 2048
    dropout: float = 0.1
    pre_norm: bool = False  # DETR's --pre_norm: LayerNorm before each transformer sub-layer
    # "" = DETR's 1x1 input projection; "group": + GroupNorm(32) as Deformable DETR's, which
    # keeps the tokens of a from-scratch trunk apart (their shared mean dominates otherwise)
    input_proj_norm: str = ""
    head_hidden_dim: int = 256
    head_layers: int = 3
    class_head_layers: int = 3  # the paper's 3-layer class MLP; 1 = DETR's single Linear
    rotation_frame: str = "egocentric"  # or "allocentric" (converted to egocentric in forward)
    aux_loss: bool = True
    input_size: tuple[int, ...] = ()  # (H, W) [px] images are resized to; () = as given.
    # A model learns its training camera: resizing scales the intrinsics, and predict() resizes
    # the same way. camera_K: (fx, fy, cx, cy) [px] of the training images at their file size
    # camera_size (H, W) [px] (set by t6d.train from the dataset); () = YCB-Video's 640 x 480
    # camera (sim.camera.YCBV_INTRINSICS), which every dataset of this project used before the
    # fields existed. Poses of images from another camera are transferred to it
    # (t6d.camera_transfer.transfer_to_frame), the two compared at the network's input.
    camera_K: tuple[float, ...] = ()
    camera_size: tuple[int, ...] = ()
    # The zoom-in crops the network was trained on (t6d.zoom.ZoomConfig's fields; set by t6d.train:
    # {} when its last run trained with zoom_probability 0). A model that never saw a crop answers
    # a crop with no pose, so the zoom-in pass (t6d+zoom) refuses it and makes its crops as trained.
    zoom_crops: dict[str, float] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)  # free-form notes; not compared on load

    def __post_init__(self) -> None:
        if self.backbone not in BACKBONES:
            raise ValueError(f"backbone must be one of {BACKBONES}, found {self.backbone!r}")
        if self.backbone_norm not in ("frozen", "batch"):
            raise ValueError(f"backbone_norm must be 'frozen' or 'batch', found {self.backbone_norm!r}")
        if self.input_proj_norm not in ("", "group"):
            raise ValueError(f"input_proj_norm must be '' or 'group', found {self.input_proj_norm!r}")
        if self.input_proj_norm == "group" and self.hidden_dim % 32:
            raise ValueError(f"input_proj_norm='group' needs hidden_dim divisible by 32, found {self.hidden_dim}")
        if self.rotation_frame not in ROTATION_FRAMES:
            raise ValueError(f"rotation_frame must be one of {ROTATION_FRAMES}, found {self.rotation_frame!r}")
        if self.num_classes < 1 or self.num_queries < 1:
            raise ValueError(f"num_classes and num_queries must be >= 1, found {self.num_classes}, {self.num_queries}")
        if self.hidden_dim % self.nheads:
            raise ValueError(f"hidden_dim ({self.hidden_dim}) must be divisible by nheads ({self.nheads})")
        ids = tuple(int(i) for i in self.obj_ids) or tuple(range(1, self.num_classes + 1))
        if len(ids) != self.num_classes:
            raise ValueError(f"obj_ids has {len(ids)} entries, expected num_classes = {self.num_classes}")
        object.__setattr__(self, "obj_ids", ids)
        size = tuple(int(v) for v in self.input_size)
        if size and (len(size) != 2 or min(size) < 32):
            raise ValueError(f"input_size must be () or (H, W) with H, W >= 32, found {self.input_size}")
        object.__setattr__(self, "input_size", size)
        camera = tuple(float(v) for v in self.camera_K)
        if camera and (len(camera) != 4 or not all(np.isfinite(camera)) or min(camera[:2]) <= 0):
            raise ValueError(f"camera_K must be () or (fx, fy, cx, cy) [px] with fx, fy > 0, found {self.camera_K}")
        object.__setattr__(self, "camera_K", camera)
        camera_size = tuple(int(v) for v in self.camera_size)
        if camera_size and (len(camera_size) != 2 or min(camera_size) < 1):
            raise ValueError(f"camera_size must be () or (H, W) [px], found {self.camera_size}")
        if bool(camera) != bool(camera_size):
            raise ValueError("camera_K and camera_size go together: both () or both set")
        object.__setattr__(self, "camera_size", camera_size)
        if not isinstance(self.zoom_crops, dict) or not all(isinstance(v, (int, float)) for v in self.zoom_crops.values()):
            raise ValueError(f"zoom_crops must be a dict of numbers (t6d.zoom.ZoomConfig's fields), found {self.zoom_crops!r}")

    @property
    def feature_stride(self) -> int:
        """Input pixels per cell of the feature map the decoder reads: 32, 16 with DC5."""
        return 16 if self.dilation else 32

    @property
    def camera_matrix(self) -> np.ndarray:
        """(3, 3) intrinsics [px] of the training images at their file size ``camera_image_size``
        (``camera_K``, else YCB-Video's)."""
        from sim.camera import YCBV_INTRINSICS

        if not self.camera_K:
            return YCBV_INTRINSICS.K
        fx, fy, cx, cy = self.camera_K
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    @property
    def camera_image_size(self) -> tuple[int, int]:
        """(H, W) [px] of the training images (``camera_size``, else YCB-Video's 480 x 640)."""
        from sim.camera import YCBV_INTRINSICS

        return tuple(self.camera_size) or (YCBV_INTRINSICS.height, YCBV_INTRINSICS.width)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["obj_ids"] = list(self.obj_ids)
        d["input_size"] = list(self.input_size)
        d["camera_K"] = list(self.camera_K)
        d["camera_size"] = list(self.camera_size)
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> T6DConfig:
        return dataclass_from_dict(cls, d, tuple_fields=("obj_ids", "input_size", "camera_K", "camera_size"))

    def differences(self, other: T6DConfig) -> dict[str, tuple[Any, Any]]:
        """Fields (but ``extra``) whose values differ: name -> (self's, other's)."""
        a, b = self.to_dict(), other.to_dict()
        return {k: (a[k], b[k]) for k in a if k != "extra" and a[k] != b[k]}


def dataclass_from_dict(cls, d: dict[str, Any], tuple_fields: tuple[str, ...] = ()):
    """``cls(**d)`` for a frozen config dataclass read from JSON: unknown fields are refused by
    name, and the JSON lists of ``tuple_fields`` become tuples again."""
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ValueError(f"unknown {cls.__name__} fields {unknown}; known fields: {sorted(known)}")
    d = dict(d)
    for key in tuple_fields:
        if key in d:
            d[key] = tuple(d[key])
    return cls(**d)
