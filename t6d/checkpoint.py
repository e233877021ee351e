"""Loading pretrained weights and saving / loading this model's own checkpoints.

- ``load_detr_checkpoint``: an official DETR checkpoint (``{"model": state_dict}``, e.g.
  detr-r50-e632da11.pth) into T6D-Direct. DETR's key names are this model's, except the class
  head: DETR's ``class_embed`` is one Linear, T6D-Direct's a 3-layer MLP, so DETR's
  ``class_embed.{weight,bias}`` map onto its last layer ``class_embed.layers.2``. Tensors whose
  shapes differ (class count, query count, a smaller backbone) keep their fresh initialisation.
- ``load_torchvision_resnet``: a torchvision ImageNet ResNet state dict into the backbone
  (``fc.*`` is not used).
- ``save_model`` / ``load_model``: this model's weights with its configuration as JSON,
  as safetensors (``.safetensors``, config in the metadata) or torch (anything else,
  ``{"model": state_dict, "config": dict}``).
- ``average_models``: the uniform "soup" of checkpoints of one configuration (Wortsman et al.
  2022), e.g. runs fine-tuned from the same weights on different images.
Every loader returns a ``LoadReport`` of what was loaded, missing, unexpected and re-initialised.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import torch
from torch import nn

from t6d.errors import CheckpointError, ConfigMismatchError, NoConfigError
from t6d.models import T6DConfig, T6DDirect, build_model

# DETR's one-Linear class head maps onto the last layer of T6D-Direct's class MLP.
DETR_CLASS_KEYS = ("class_embed.weight", "class_embed.bias")
BACKBONE_PREFIX = "backbone.0.body."


@dataclass
class LoadReport:
    loaded: list[str] = field(default_factory=list)  # model keys filled from the file
    missing: list[str] = field(default_factory=list)  # model keys the file has no tensor for
    unexpected: list[str] = field(default_factory=list)  # file keys the model has no place for
    reinitialized: list[str] = field(default_factory=list)  # "key: file shape -> model shape"

    def summary(self) -> str:
        return (f"loaded {len(self.loaded)}, missing {len(self.missing)}, unexpected {len(self.unexpected)}, "
                f"re-initialised {len(self.reinitialized)}")


def unreadable_checkpoint(path: Path, error: Exception) -> CheckpointError:
    """The one message for a file that does not read as a checkpoint: what it should be, in one
    line (the reader's own error, torch's unpickling advice say more than a user can act on, and
    stay on the exception's cause)."""
    return CheckpointError(f"{path}: not a checkpoint (expected a .safetensors file written by t6d train, or a "
                           f"torch file of DETR weights, .pth; reading it raised {type(error).__name__})")


def read_state_dict(source: str | os.PathLike | dict) -> dict[str, torch.Tensor]:
    """A state dict from a path or a dict, unwrapping ``{"model": ...}`` / ``{"state_dict": ...}``."""
    if isinstance(source, dict):
        obj = source
    else:
        path = Path(source)
        if not path.is_file():
            raise CheckpointError(f"{path}: no such checkpoint file")
        try:
            if path.suffix == ".safetensors":
                from safetensors.torch import load_file
                obj = load_file(str(path))
            else:
                obj = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as e:  # noqa: BLE001 - any unreadable file is reported the same way
            raise unreadable_checkpoint(path, e) from e
    for key in ("model", "state_dict"):
        if isinstance(obj, dict) and isinstance(obj.get(key), dict):
            obj = obj[key]
    if not isinstance(obj, dict) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise CheckpointError(f"{source if not isinstance(source, dict) else 'state dict'}: "
                              "expected a dict of tensors (or {'model': dict of tensors})")
    return obj


def _load_mapped(model: nn.Module, tensors: dict[str, torch.Tensor]) -> LoadReport:
    """Copy ``tensors`` (already in the model's key names) into the model, shape-checked."""
    own = model.state_dict()
    report = LoadReport()
    update = {}
    for key, value in tensors.items():
        if key.endswith("num_batches_tracked"):
            continue
        if key not in own:
            report.unexpected.append(key)
        elif own[key].shape != value.shape:
            report.reinitialized.append(f"{key}: {tuple(value.shape)} -> {tuple(own[key].shape)}")
        else:
            update[key] = value.to(own[key].dtype)
            report.loaded.append(key)
    reinit = {r.split(":")[0] for r in report.reinitialized}
    # num_batches_tracked (trainable BatchNorm only) is a counter, not a weight.
    report.missing = [k for k in own if k not in update and k not in reinit and not k.endswith("num_batches_tracked")]
    model.load_state_dict({**own, **update})
    return report


def load_detr_checkpoint(model: T6DDirect, source: str | os.PathLike | dict) -> LoadReport:
    """Initialise T6D-Direct from a DETR checkpoint; the translation and rotation heads are new
    and so reported missing."""
    tensors = read_state_dict(source)
    last = f"class_embed.layers.{model.config.class_head_layers - 1}."
    return _load_mapped(model, {(last + k.split(".")[-1] if k in DETR_CLASS_KEYS else k): v for k, v in tensors.items()})


def load_torchvision_resnet(model: T6DDirect, source: str | os.PathLike | dict) -> LoadReport:
    """Initialise the backbone from a torchvision ResNet state dict (``conv1.weight``, ...).

    Only backbone keys are considered: ``missing`` lists backbone keys the file lacks."""
    tensors = read_state_dict(source)
    report = _load_mapped(model, {BACKBONE_PREFIX + k: v for k, v in tensors.items()})
    report.missing = [k for k in report.missing if k.startswith(BACKBONE_PREFIX)]
    report.unexpected = [k[len(BACKBONE_PREFIX):] for k in report.unexpected]
    return report


def save_model(model: T6DDirect, path: str | os.PathLike, dtype: torch.dtype | None = None) -> Path:
    """Write weights + config; ``.safetensors`` or torch format by suffix. Written atomically.
    ``dtype`` (e.g. ``torch.float16``, half the size) stores the floating-point tensors in it;
    :func:`load_model` loads them into the model's float32 parameters."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    if dtype is not None:
        state = {k: v.to(dtype) if v.is_floating_point() else v for k, v in state.items()}
    if path.suffix == ".safetensors":
        from safetensors.torch import save_file
        save_file(state, str(tmp), metadata={"t6d_config": model.config.to_json(), "format": "pt"})
    else:
        torch.save({"model": state, "config": model.config.to_dict()}, tmp)
    os.replace(tmp, path)
    return path


def read_config(path: str | os.PathLike) -> T6DConfig:
    """The configuration stored in one of this model's checkpoints."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        if path.suffix == ".safetensors":
            from safetensors import safe_open
            with safe_open(str(path), framework="pt") as f:
                raw = (f.metadata() or {}).get("t6d_config")
            config = json.loads(raw) if raw else None
        else:
            config = torch.load(path, map_location="cpu", weights_only=True).get("config")
    except Exception as e:  # noqa: BLE001
        raise unreadable_checkpoint(path, e) from e
    if not isinstance(config, dict):
        raise NoConfigError(f"{path}: holds no T6D-Direct configuration (is it a DETR or ImageNet file? "
                              "use load_detr_checkpoint / load_torchvision_resnet)")
    try:
        return T6DConfig.from_dict(config)
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: invalid configuration: {e}") from e


def carry_class_rows(state: dict[str, torch.Tensor], from_ids, model: T6DDirect) -> dict[str, torch.Tensor]:
    """``state`` (a checkpoint of a model whose class ``k`` is object ``from_ids[k]``) with its
    class head's last layer re-laid for ``model``'s objects (``model.config.obj_ids``): each
    object both know keeps its row, the "no object" row stays last, an object the checkpoint
    never saw keeps ``model``'s fresh initialisation. Every other weight is untouched (the box
    and pose heads are class-agnostic). The way a 5-object checkpoint starts a 21-object run."""
    to_ids = tuple(int(i) for i in model.config.obj_ids)
    from_ids = tuple(int(i) for i in from_ids)
    if from_ids == to_ids:
        return state
    if len(set(from_ids)) != len(from_ids) or len(set(to_ids)) != len(to_ids):
        raise CheckpointError(f"object ids repeat: checkpoint {from_ids}, model {to_ids}")
    own = model.state_dict()
    last = max(int(k.split(".")[2]) for k in own if k.startswith("class_embed.layers."))
    out = dict(state)
    for kind in ("weight", "bias"):
        key = f"class_embed.layers.{last}.{kind}"
        old = state[key]
        if old.shape[0] != len(from_ids) + 1:
            raise CheckpointError(f"{key}: {old.shape[0]} rows for the checkpoint's {len(from_ids)} objects + 'no object'")
        rows = own[key].clone()
        for i, obj_id in enumerate(to_ids):
            if obj_id in from_ids:
                rows[i] = old[from_ids.index(obj_id)]
        rows[-1] = old[-1]
        out[key] = rows
    return out


def load_model(path: str | os.PathLike, config: T6DConfig | None = None, device: str | torch.device = "cpu",
               ignore: tuple[str, ...] = ()) -> T6DDirect:
    """Build the model a checkpoint describes and load its weights.

    With ``config`` given, refuse (ConfigMismatchError) a checkpoint saved with another one, but
    for the fields named in ``ignore``."""
    stored = read_config(path)
    if config is not None:
        diff = {k: v for k, v in config.differences(stored).items() if k not in ignore}
        if diff:
            lines = ", ".join(f"{k}: expected {a!r}, checkpoint has {b!r}" for k, (a, b) in diff.items())
            raise ConfigMismatchError(f"{path}: configuration does not match ({lines})")
    model = build_model(stored)
    state = read_state_dict(path)
    try:
        result = model.load_state_dict(state, strict=False)
    except RuntimeError as e:  # shape mismatches
        raise CheckpointError(f"{path}: weights do not fit its own configuration ({e})") from e
    if result.missing_keys or result.unexpected_keys:
        raise CheckpointError(f"{path}: weights do not fit its own configuration "
                              f"(missing {result.missing_keys[:5]}, unexpected {result.unexpected_keys[:5]})")
    return model.to(device)


SOUP_TOLERATED = ("dropout",)  # T6DConfig fields in which averaged checkpoints may differ


def average_models(paths: list[str | os.PathLike]) -> T6DDirect:
    """The uniform soup of this model's checkpoints: every floating-point parameter and buffer the
    mean of theirs (BatchNorm's running statistics included; integer buffers such as
    ``num_batches_tracked`` from the first). All must share the first one's configuration
    (ConfigMismatchError otherwise) but for the fields of ``SOUP_TOLERATED`` (no weights, nothing
    at inference: a run fine-tuned without dropout averages with its parent); the soup keeps the
    first one's value of those and lists every checkpoint's in ``config.extra["soup_of"]``. The
    mean is taken in float64."""
    if len(paths) < 2:
        raise CheckpointError(f"averaging needs at least two checkpoints, got {len(paths)}")
    soup = load_model(paths[0])
    total = {k: v.double() for k, v in soup.state_dict().items() if v.is_floating_point()}
    tolerated = {f: [getattr(soup.config, f)] for f in SOUP_TOLERATED}
    for path in paths[1:]:
        model = load_model(path, config=soup.config, ignore=SOUP_TOLERATED)
        for f in SOUP_TOLERATED:
            tolerated[f].append(getattr(model.config, f))
        state = model.state_dict()
        for k in total:
            total[k] += state[k].double()
    soup.load_state_dict({k: (v / len(paths)) for k, v in total.items()}, strict=False)
    if any(len(set(v)) > 1 for v in tolerated.values()):
        soup.config = replace(soup.config, extra={**soup.config.extra, "soup_of": tolerated})
    return soup
