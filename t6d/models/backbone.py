"""ResNet backbones with frozen batch norm, after DETR's ``models/backbone.py``.

The ResNets are written here (torchvision is not a dependency) with torchvision's parameter
names (``conv1``, ``bn1``, ``layer1.0.conv1``, ``layer1.0.downsample.0`` ...), so torchvision
ImageNet state dicts and DETR checkpoints load as they are. Changes from torchvision/DETR:
- only ResNet-18/34/50 (BasicBlock / Bottleneck, stride on the 3x3 conv as torchvision's v1.5);
- no ``avgpool``/``fc``: the body returns the ``layer4`` feature map, 32x down-sampled;
- every batch norm is a ``FrozenBatchNorm2d`` (DETR's choice for a pretrained backbone), or,
  with ``norm="batch"``, a trainable ``nn.BatchNorm2d``, for training from scratch (no
  pretrained weights can be fetched here), where frozen identity statistics leave the trunk
  without normalisation.
"""

from __future__ import annotations

import torch
from torch import nn

from t6d.models.position_encoding import PositionEmbeddingSine


class FrozenBatchNorm2d(nn.Module):
    """BatchNorm2d whose statistics and affine parameters are fixed buffers (DETR's).

    Holds ``weight``, ``bias``, ``running_mean``, ``running_var`` as buffers, so they load from a
    normal BatchNorm2d state dict but never train; ``num_batches_tracked`` is dropped on load.
    """

    def __init__(self, n: int, eps: float = 1e-5):
        super().__init__()
        self.eps = eps
        self.register_buffer("weight", torch.ones(n))
        self.register_buffer("bias", torch.zeros(n))
        self.register_buffer("running_mean", torch.zeros(n))
        self.register_buffer("running_var", torch.ones(n))

    def _load_from_state_dict(self, state_dict, prefix, local_metadata, strict, missing_keys,
                              unexpected_keys, error_msgs):
        state_dict.pop(prefix + "num_batches_tracked", None)
        super()._load_from_state_dict(state_dict, prefix, local_metadata, strict, missing_keys,
                                      unexpected_keys, error_msgs)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # Reshaped up front to stay fuser-friendly, as in DETR.
        scale = self.weight.reshape(1, -1, 1, 1) * (self.running_var.reshape(1, -1, 1, 1) + self.eps).rsqrt()
        bias = self.bias.reshape(1, -1, 1, 1) - self.running_mean.reshape(1, -1, 1, 1) * scale
        return x * scale + bias


def _conv3x3(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, 3, stride=stride, padding=dilation, dilation=dilation, bias=False)


def _conv1x1(cin: int, cout: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, 1, stride=stride, bias=False)


NORM_LAYERS: dict[str, type[nn.Module]] = {"frozen": FrozenBatchNorm2d, "batch": nn.BatchNorm2d}


class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, inplanes: int, planes: int, stride: int = 1, downsample: nn.Module | None = None,
                 norm: type[nn.Module] = FrozenBatchNorm2d, dilation: int = 1):
        super().__init__()
        self.conv1 = _conv3x3(inplanes, planes, stride, dilation)
        self.bn1 = norm(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = _conv3x3(planes, planes, dilation=dilation)
        self.bn2 = norm(planes)
        self.downsample = downsample

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, inplanes: int, planes: int, stride: int = 1, downsample: nn.Module | None = None,
                 norm: type[nn.Module] = FrozenBatchNorm2d, dilation: int = 1):
        super().__init__()
        self.conv1 = _conv1x1(inplanes, planes)
        self.bn1 = norm(planes)
        self.conv2 = _conv3x3(planes, planes, stride, dilation)
        self.bn2 = norm(planes)
        self.conv3 = _conv1x1(planes, planes * self.expansion)
        self.bn3 = norm(planes * self.expansion)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return self.relu(out + identity)


RESNET_SPECS: dict[str, tuple[type[nn.Module], tuple[int, int, int, int]]] = {
    "resnet18": (BasicBlock, (2, 2, 2, 2)),
    "resnet34": (BasicBlock, (3, 4, 6, 3)),
    "resnet50": (Bottleneck, (3, 4, 6, 3)),
}


class ResNet(nn.Module):
    """torchvision's ResNet trunk without ``avgpool``/``fc``: [B, 3, H, W] -> [B, C, H/32, W/32];
    with ``dilation`` (DETR's DC5, torchvision's ``replace_stride_with_dilation=[False, False,
    True]``) ``layer4`` keeps ``layer3``'s resolution, its 3x3 convolutions dilated by 2 from its
    second block on: [B, C, H/16, W/16], the same parameters. Unlike torchvision, the BasicBlock
    of ResNet-18/34 dilates too."""

    def __init__(self, name: str, norm: str = "frozen", dilation: bool = False):
        super().__init__()
        if name not in RESNET_SPECS:
            raise ValueError(f"unknown backbone {name!r}; expected one of {sorted(RESNET_SPECS)}")
        if norm not in NORM_LAYERS:
            raise ValueError(f"unknown backbone norm {norm!r}; expected one of {sorted(NORM_LAYERS)}")
        block, layers = RESNET_SPECS[name]
        self.norm = NORM_LAYERS[norm]
        self.inplanes = 64
        self.conv1 = nn.Conv2d(3, 64, kernel_size=7, stride=2, padding=3, bias=False)
        self.bn1 = self.norm(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(kernel_size=3, stride=2, padding=1)
        self.layer1 = self._make_layer(block, 64, layers[0])
        self.layer2 = self._make_layer(block, 128, layers[1], stride=2)
        self.layer3 = self._make_layer(block, 256, layers[2], stride=2)
        self.layer4 = self._make_layer(block, 512, layers[3], stride=1 if dilation else 2, dilation=2 if dilation else 1)
        self.num_channels = 512 * block.expansion
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    def _make_layer(self, block, planes: int, blocks: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
        """``dilation`` > 1: the layer's first block undilated (torchvision's ``previous_dilation``),
        the others dilated."""
        downsample = None
        if stride != 1 or self.inplanes != planes * block.expansion:
            downsample = nn.Sequential(
                _conv1x1(self.inplanes, planes * block.expansion, stride),
                self.norm(planes * block.expansion),
            )
        layers = [block(self.inplanes, planes, stride, downsample, self.norm)]
        self.inplanes = planes * block.expansion
        layers += [block(self.inplanes, planes, norm=self.norm, dilation=dilation) for _ in range(1, blocks)]
        return nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        return self.layer4(self.layer3(self.layer2(self.layer1(x))))


class Backbone(nn.Module):
    """ResNet body; stem and ``layer1`` frozen as in DETR (all of it when not trained). With
    ``norm="batch"`` (training from scratch: nothing pretrained to keep) every layer trains."""

    def __init__(self, name: str, train_backbone: bool = True, norm: str = "frozen", dilation: bool = False):
        super().__init__()
        self.body = ResNet(name, norm, dilation)
        self.num_channels = self.body.num_channels
        trained = ("layer2", "layer3", "layer4") if norm == "frozen" else ("",)
        for pname, parameter in self.body.named_parameters():
            if not train_backbone or not pname.startswith(trained):
                parameter.requires_grad_(False)

    def forward(self, images: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """images [B, 3, H, W], mask [B, H, W] (True = padding) -> features, feature mask."""
        features = self.body(images)  # [B, C, H/32, W/32] (H/16, W/16 dilated)
        feature_mask = nn.functional.interpolate(mask[None].float(), size=features.shape[-2:])[0].bool()
        return features, feature_mask


class Joiner(nn.Sequential):
    """(backbone, position embedding) as DETR's, so keys read ``backbone.0.body.*``."""

    def __init__(self, backbone: Backbone, position_embedding: PositionEmbeddingSine):
        super().__init__(backbone, position_embedding)
        self.num_channels = backbone.num_channels

    def forward(self, images: torch.Tensor, mask: torch.Tensor):
        features, feature_mask = self[0](images, mask)
        pos = self[1](feature_mask).to(features.dtype)
        return features, feature_mask, pos
