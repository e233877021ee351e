"""Pretrained-weight loaders (DETR, torchvision ResNet) and this model's own checkpoints."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from t6d.checkpoint import average_models, load_detr_checkpoint, load_model, load_torchvision_resnet, read_config, save_model
from t6d.errors import CheckpointError, ConfigMismatchError
from t6d.models import T6DConfig, build_model

from model_helpers import tiny_config


def resnet50_spec(prefix: str, with_num_batches_tracked: bool) -> dict[str, tuple[int, ...]]:
    """torchvision ResNet-50 names and shapes, written out from the architecture (not from our model)."""
    spec = {f"{prefix}conv1.weight": (64, 3, 7, 7)}

    def bn(name, n):
        for p in ("weight", "bias", "running_mean", "running_var"):
            spec[f"{name}.{p}"] = (n,)
        if with_num_batches_tracked:
            spec[f"{name}.num_batches_tracked"] = ()

    bn(f"{prefix}bn1", 64)
    inplanes = 64
    for layer, (blocks, planes) in enumerate(zip((3, 4, 6, 3), (64, 128, 256, 512)), start=1):
        for b in range(blocks):
            base = f"{prefix}layer{layer}.{b}"
            spec[f"{base}.conv1.weight"] = (planes, inplanes, 1, 1)
            bn(f"{base}.bn1", planes)
            spec[f"{base}.conv2.weight"] = (planes, planes, 3, 3)
            bn(f"{base}.bn2", planes)
            spec[f"{base}.conv3.weight"] = (planes * 4, planes, 1, 1)
            bn(f"{base}.bn3", planes * 4)
            if b == 0:
                spec[f"{base}.downsample.0.weight"] = (planes * 4, inplanes, 1, 1)
                bn(f"{base}.downsample.1", planes * 4)
            inplanes = planes * 4
    return spec


def detr_r50_spec(num_classes: int = 91, num_queries: int = 100) -> dict[str, tuple[int, ...]]:
    """DETR-R50's published state-dict names and shapes (detr-r50-e632da11.pth layout)."""
    spec = resnet50_spec("backbone.0.body.", with_num_batches_tracked=False)
    d, ffn = 256, 2048

    def attn(name):
        spec.update({f"{name}.in_proj_weight": (3 * d, d), f"{name}.in_proj_bias": (3 * d,),
                     f"{name}.out_proj.weight": (d, d), f"{name}.out_proj.bias": (d,)})

    def ffn_norms(base, norms):
        spec.update({f"{base}.linear1.weight": (ffn, d), f"{base}.linear1.bias": (ffn,),
                     f"{base}.linear2.weight": (d, ffn), f"{base}.linear2.bias": (d,)})
        for n in norms:
            spec.update({f"{base}.{n}.weight": (d,), f"{base}.{n}.bias": (d,)})

    for i in range(6):
        attn(f"transformer.encoder.layers.{i}.self_attn")
        ffn_norms(f"transformer.encoder.layers.{i}", ("norm1", "norm2"))
        attn(f"transformer.decoder.layers.{i}.self_attn")
        attn(f"transformer.decoder.layers.{i}.multihead_attn")
        ffn_norms(f"transformer.decoder.layers.{i}", ("norm1", "norm2", "norm3"))
    spec.update({"transformer.decoder.norm.weight": (d,), "transformer.decoder.norm.bias": (d,),
                 "class_embed.weight": (num_classes + 1, d), "class_embed.bias": (num_classes + 1,),
                 "bbox_embed.layers.0.weight": (d, d), "bbox_embed.layers.0.bias": (d,),
                 "bbox_embed.layers.1.weight": (d, d), "bbox_embed.layers.1.bias": (d,),
                 "bbox_embed.layers.2.weight": (4, d), "bbox_embed.layers.2.bias": (4,),
                 "query_embed.weight": (num_queries, d),
                 "input_proj.weight": (d, 2048, 1, 1), "input_proj.bias": (d,)})
    return spec


def random_state(spec, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {k: (torch.randint(0, 100, s, generator=g) if s == () else torch.randn(s, generator=g)) for k, s in spec.items()}


@pytest.fixture(scope="module")
def paper_model():
    return build_model(T6DConfig())


def test_detr_r50_checkpoint_maps_every_shared_tensor(paper_model, tmp_path):
    state = random_state(detr_r50_spec())
    path = tmp_path / "detr-r50.pth"
    torch.save({"model": state, "args": None, "epoch": 499}, path)
    report = load_detr_checkpoint(paper_model, path)
    assert report.unexpected == []
    # COCO's 92 classes and 100 queries do not fit 22 classes and 20 queries.
    assert sorted(r.split(":")[0] for r in report.reinitialized) == [
        "class_embed.layers.2.bias", "class_embed.layers.2.weight", "query_embed.weight"]
    # The new heads (and the class MLP's first layers) are what DETR does not have.
    assert {k.rsplit(".", 1)[0] for k in report.missing} == {
        "class_embed.layers.0", "class_embed.layers.1", "translation_embed.layers.0", "translation_embed.layers.1",
        "translation_embed.layers.2", "rotation_embed.layers.0", "rotation_embed.layers.1", "rotation_embed.layers.2"}
    assert len(report.loaded) == len(state) - 3
    own = paper_model.state_dict()
    for key in ("backbone.0.body.layer1.0.conv1.weight", "backbone.0.body.layer3.5.bn2.running_var",
                "transformer.encoder.layers.0.self_attn.in_proj_weight", "transformer.decoder.layers.5.norm3.bias",
                "bbox_embed.layers.2.weight", "input_proj.weight"):
        assert torch.equal(own[key], state[key]), key


def test_detr_checkpoint_with_matching_heads_loads_class_head_and_queries(tmp_path):
    model = build_model(T6DConfig())
    state = random_state(detr_r50_spec(num_classes=21, num_queries=20), seed=1)
    report = load_detr_checkpoint(model, {"model": state})
    assert report.reinitialized == [] and report.unexpected == []
    assert torch.equal(model.class_embed.layers[2].weight, state["class_embed.weight"])
    assert torch.equal(model.query_embed.weight, state["query_embed.weight"])


def test_torchvision_resnet50_loads_into_the_backbone(paper_model):
    spec = resnet50_spec("", with_num_batches_tracked=True)
    spec.update({"fc.weight": (1000, 2048), "fc.bias": (1000,)})
    state = random_state(spec, seed=2)
    report = load_torchvision_resnet(paper_model, state)
    assert report.missing == [] and report.reinitialized == []
    assert sorted(report.unexpected) == ["fc.bias", "fc.weight"]
    assert torch.equal(paper_model.backbone[0].body.layer4[2].conv3.weight, state["layer4.2.conv3.weight"])


def test_resnet50_weights_into_a_resnet18_backbone_are_reported_not_forced():
    model = build_model(tiny_config())
    report = load_torchvision_resnet(model, random_state(resnet50_spec("", True)))
    assert report.reinitialized and "backbone.0.body.conv1.weight" in report.loaded


@pytest.mark.parametrize("suffix", [".safetensors", ".pth"])
def test_own_checkpoint_round_trip_keeps_weights_and_config(tmp_path, suffix):
    torch.manual_seed(0)
    model = build_model(tiny_config(obj_ids=(2, 4, 6))).eval()
    path = save_model(model, tmp_path / f"model{suffix}")
    assert read_config(path) == model.config
    loaded = load_model(path).eval()
    x = torch.randn(1, 3, 64, 96)
    with torch.inference_mode():
        assert torch.equal(model(x).translation, loaded(x).translation)
    assert not list(tmp_path.glob("*.tmp"))


def test_checkpoint_with_another_config_is_refused_with_the_difference(tmp_path):
    path = save_model(build_model(tiny_config()), tmp_path / "m.safetensors")
    with pytest.raises(ConfigMismatchError, match="dec_layers: expected 3, checkpoint has 2"):
        load_model(path, config=tiny_config(dec_layers=3))


def test_average_of_checkpoints_is_the_mean_of_every_float_tensor(tmp_path):
    config = tiny_config()
    paths, states = [], []
    for seed in range(3):
        torch.manual_seed(seed)
        model = build_model(config)
        for module in model.modules():  # distinct BatchNorm statistics, so buffers are averaged too
            if isinstance(module, torch.nn.BatchNorm2d):
                module.running_mean.normal_()
        states.append(model.state_dict())
        paths.append(save_model(model, tmp_path / f"m{seed}.safetensors"))
    soup = average_models(paths).state_dict()
    assert soup.keys() == states[0].keys()
    for k, v in soup.items():
        if v.is_floating_point():
            expected = sum(s[k].double() for s in states) / 3
            torch.testing.assert_close(v.double(), expected, rtol=0, atol=1e-6)
        else:
            assert torch.equal(v, states[0][k])
    other = save_model(build_model(tiny_config(dec_layers=3)), tmp_path / "other.safetensors")
    with pytest.raises(ConfigMismatchError, match="dec_layers"):
        average_models([paths[0], other])
    with pytest.raises(CheckpointError, match="at least two"):
        average_models(paths[:1])


def test_average_of_a_run_fine_tuned_without_dropout_and_its_parent_records_both_dropouts(tmp_path):
    torch.manual_seed(0)
    parent = build_model(tiny_config(dropout=0.1))
    torch.manual_seed(1)
    child = build_model(tiny_config(dropout=0.0))
    paths = [save_model(parent, tmp_path / "parent.safetensors"), save_model(child, tmp_path / "child.safetensors")]
    soup = average_models(paths)
    assert soup.config.dropout == 0.1 and soup.config.extra["soup_of"] == {"dropout": [0.1, 0.0]}
    a, b = parent.state_dict(), child.state_dict()
    for k, v in soup.state_dict().items():
        if v.is_floating_point():
            torch.testing.assert_close(v.double(), (a[k].double() + b[k].double()) / 2, rtol=0, atol=1e-6)
    reread = load_model(save_model(soup, tmp_path / "soup.safetensors"))
    assert reread.config.extra["soup_of"] == {"dropout": [0.1, 0.0]}
    assert "soup_of" not in average_models(paths[:1] * 2).config.extra  # one dropout: nothing to record


def test_average_checkpoints_script_writes_the_soup_and_refuses_a_mismatch_in_one_line(tmp_path):
    script = Path(__file__).resolve().parents[1] / "scripts" / "average_checkpoints.py"
    paths = []
    for seed in range(2):
        torch.manual_seed(seed)
        paths.append(str(save_model(build_model(tiny_config()), tmp_path / f"m{seed}.safetensors")))
    out = tmp_path / "soup" / "model.safetensors"
    done = subprocess.run([sys.executable, str(script), "--out", str(out), *paths], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    expected = average_models(paths).state_dict()
    for k, v in load_model(out).state_dict().items():
        assert torch.equal(v, expected[k])
    other = str(save_model(build_model(tiny_config(dec_layers=3)), tmp_path / "other.safetensors"))
    bad = subprocess.run([sys.executable, str(script), "--out", str(tmp_path / "bad.safetensors"), paths[0], other],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.count("\n") == 1 and "dec_layers" in bad.stderr
    assert not (tmp_path / "bad.safetensors").exists()


def test_bad_checkpoint_files_give_clear_errors(tmp_path):
    with pytest.raises(CheckpointError, match="no such checkpoint file"):
        load_model(tmp_path / "missing.pth")
    garbage = tmp_path / "garbage.pth"
    garbage.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="garbage.pth: not a checkpoint"):
        load_detr_checkpoint(build_model(tiny_config()), garbage)
    detr_only = tmp_path / "detr.pth"
    torch.save({"model": {"query_embed.weight": torch.zeros(100, 256)}}, detr_only)
    with pytest.raises(CheckpointError, match="holds no T6D-Direct configuration"):
        load_model(detr_only)
    not_tensors = tmp_path / "list.pth"
    torch.save([1, 2, 3], not_tensors)
    with pytest.raises(CheckpointError, match="expected a dict of tensors"):
        load_detr_checkpoint(build_model(tiny_config()), not_tensors)


def test_detr_class_head_loads_into_a_single_linear_class_head():
    model = build_model(T6DConfig(num_classes=91, num_queries=100, class_head_layers=1))
    state = random_state(detr_r50_spec(), seed=3)
    report = load_detr_checkpoint(model, state)
    assert report.reinitialized == [] and report.unexpected == []
    assert torch.equal(model.class_embed.layers[0].weight, state["class_embed.weight"])
    assert not any(k.startswith("class_embed") for k in report.missing)
