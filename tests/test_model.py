"""T6D-Direct's architecture: shapes, frozen parts, gradients, inference API."""

import numpy as np
import pytest
import torch

from t6d.models import FrozenBatchNorm2d, T6DConfig, build_model
from t6d.models.criterion import build_criterion
from t6d.models.t6d_direct import MLP

from model_helpers import object_models, random_target, tiny_config


@pytest.fixture(scope="module")
def paper_model():
    torch.manual_seed(0)
    return build_model(T6DConfig()).eval()


def test_paper_configuration_output_shapes_at_480x640_batch_2(paper_model):
    with torch.inference_mode():
        out = paper_model(torch.randn(2, 3, 480, 640))
    assert out.logits.shape == (2, 20, 22)
    assert out.boxes.shape == (2, 20, 4)
    assert out.translation.shape == (2, 20, 3)
    assert out.rotation.shape == (2, 20, 3, 3)
    assert out.rotation_6d.shape == (2, 20, 6)
    assert len(out.aux) == 5 and all(a.logits.shape == (2, 20, 22) for a in out.aux)
    assert ((out.boxes >= 0) & (out.boxes <= 1)).all()
    eye = torch.eye(3).expand(2, 20, 3, 3)
    assert torch.allclose(out.rotation.transpose(-1, -2) @ out.rotation, eye, atol=1e-5)


def test_paper_configuration_matches_detr_r50_layout(paper_model):
    m = paper_model
    assert m.backbone[0].body.num_channels == 2048
    features = m.backbone[0].body(torch.zeros(1, 3, 480, 640))
    assert features.shape == (1, 2048, 15, 20)  # H/32 x W/32
    assert m.input_proj.weight.shape == (256, 2048, 1, 1)
    assert len(m.transformer.encoder.layers) == 6 and len(m.transformer.decoder.layers) == 6
    layer = m.transformer.encoder.layers[0]
    assert layer.self_attn.num_heads == 8 and layer.linear1.out_features == 2048 and layer.dropout.p == 0.1
    assert m.query_embed.weight.shape == (20, 256)
    for head, out_dim in ((m.class_embed, 22), (m.bbox_embed, 4), (m.translation_embed, 3), (m.rotation_embed, 6)):
        assert isinstance(head, MLP) and len(head.layers) == 3
        assert [l.out_features for l in head.layers] == [256, 256, out_dim]
    assert all(isinstance(mod, FrozenBatchNorm2d) for name, mod in m.backbone.named_modules() if "bn" in name.split(".")[-1])


def test_stem_and_layer1_are_frozen_as_in_detr(paper_model):
    for name, p in paper_model.backbone[0].body.named_parameters():
        assert p.requires_grad == name.startswith(("layer2", "layer3", "layer4")), name
    frozen = build_model(tiny_config(train_backbone=False))
    assert not any(p.requires_grad for p in frozen.backbone.parameters())


@pytest.mark.parametrize("name,channels", [("resnet18", 512), ("resnet34", 512)])
def test_smaller_backbones_share_torchvision_names(name, channels):
    m = build_model(tiny_config(backbone=name))
    keys = set(m.state_dict())
    assert "backbone.0.body.layer1.0.conv1.weight" in keys and "backbone.0.body.layer4.1.bn2.running_var" in keys
    assert not any(k.endswith("conv3.weight") for k in keys)  # basic blocks
    assert m.input_proj.in_channels == channels


@pytest.mark.parametrize("name", ["resnet18", "resnet50"])
def test_dc5_dilation_halves_the_stride_with_the_same_parameters(name):
    """DETR's DC5: layer4 dilated, a stride-16 map; a checkpoint of one setting loads into the other,
    and the first layer4 block's shortcut (stride 2 against 1) samples the same grid."""
    plain, dc5 = build_model(tiny_config(backbone=name)), build_model(tiny_config(backbone=name, dilation=True))
    assert dc5.load_state_dict(plain.state_dict()).missing_keys == []
    body_a, body_b = plain.backbone[0].body.eval(), dc5.backbone[0].body.eval()
    x = torch.randn(1, 3, 128, 160)
    assert body_a(x).shape[-2:] == (4, 5) and body_b(x).shape[-2:] == (8, 10)
    assert body_b.layer4[1].conv2.dilation == (2, 2) and body_b.layer4[0].downsample[0].stride == (1, 1)
    with torch.no_grad():
        stem = body_a.layer3(body_a.layer2(body_a.layer1(body_a.maxpool(body_a.relu(body_a.bn1(body_a.conv1(x)))))))
        shortcut_a = body_a.layer4[0].downsample[0](stem)
        shortcut_b = body_b.layer4[0].downsample[0](stem)
    # stride 1 sampled at 2 = stride 2, to the rounding of the convolution algorithms
    torch.testing.assert_close(shortcut_b[..., ::2, ::2], shortcut_a, atol=1e-4, rtol=1e-4)
    out = dc5(torch.rand(1, 3, 128, 160))
    assert out.translation.shape == (1, 6, 3)


def test_every_head_and_the_trainable_backbone_receive_gradient():
    torch.manual_seed(0)
    model = build_model(tiny_config()).train()
    criterion = build_criterion(object_models())
    out = model(torch.randn(2, 3, 96, 128))
    loss = criterion.weighted_total(criterion(out, [random_target(2, 3, 0), random_target(3, 3, 1)]))
    loss.backward()
    # DETR's decoder starts from tgt = 0, so at initialisation (zero biases) the first layer's
    # self-attention sees only zeros: its matrices and the LayerNorm gain after it get no
    # gradient, by design of DETR, not through a broken path.
    def inert(name):
        return name.startswith("transformer.decoder.layers.0.self_attn.") or name == "transformer.decoder.layers.0.norm1.weight"

    for name, p in model.named_parameters():
        if p.requires_grad and not inert(name):
            assert p.grad is not None and p.grad.abs().sum() > 0, name
    for prefix in ("class_embed", "bbox_embed", "translation_embed", "rotation_embed", "query_embed",
                   "input_proj", "transformer.encoder", "transformer.decoder", "backbone.0.body.layer4"):
        assert any(n.startswith(prefix) for n, p in model.named_parameters() if p.grad is not None), prefix


def test_allocentric_option_converts_to_egocentric_with_the_predicted_ray():
    from t6d.rotation import allocentric_to_egocentric, rotation_6d_to_matrix

    torch.manual_seed(1)
    model = build_model(tiny_config(rotation_frame="allocentric")).eval()
    with torch.inference_mode():
        out = model(torch.randn(1, 3, 64, 96))
    expected = allocentric_to_egocentric(rotation_6d_to_matrix(out.rotation_6d), out.translation)
    assert torch.allclose(out.rotation, expected, atol=1e-6)


def test_padding_mask_keeps_the_prediction_of_an_unpadded_image():
    torch.manual_seed(2)
    model = build_model(tiny_config()).eval()
    image = np.random.default_rng(0).integers(0, 255, (64, 96, 3), dtype=np.uint8)
    small = np.random.default_rng(1).integers(0, 255, (32, 64, 3), dtype=np.uint8)
    alone = model.predict(image, score_threshold=0.0)[0]
    batched = model.predict([image, small], score_threshold=0.0)
    assert len(batched) == 2 and len(batched[0]) == len(alone) == 6
    assert np.allclose(batched[0][0].t, alone[0].t, atol=1e-5)


def test_predict_returns_detections_in_pixels_and_metres():
    torch.manual_seed(3)
    model = build_model(tiny_config(obj_ids=(5, 7, 9))).eval()
    image = np.zeros((48, 80, 3), dtype=np.uint8)
    dets = model.predict(image, score_threshold=0.0)[0]
    assert len(dets) == 6
    assert all(d.obj_id in (5, 7, 9) for d in dets)
    assert [d.score for d in dets] == sorted((d.score for d in dets), reverse=True)
    for d in dets:
        assert d.R.shape == (3, 3) and d.t.shape == (3,)
        assert np.allclose(d.R.T @ d.R, np.eye(3), atol=1e-5)
        x0, y0, x1, y1 = d.box_xyxy
        assert -1 <= x0 <= x1 <= 81 and -1 <= y0 <= y1 <= 49
    assert model.predict(image, score_threshold=1.01)[0] == []
    tensor_dets = model.predict(torch.zeros(2, 3, 48, 80), score_threshold=0.0)
    assert len(tensor_dets) == 2 and np.allclose(tensor_dets[0][0].t, dets[0].t, atol=1e-5)


def test_predict_refuses_images_it_cannot_read():
    model = build_model(tiny_config()).eval()
    with pytest.raises(ValueError, match="uint8 RGB"):
        model.predict(np.zeros((10, 10), dtype=np.uint8))
    with pytest.raises(ValueError, match=r"float tensor \[B, 3, H, W\]"):
        model.predict(torch.zeros(3, 10, 10))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_predict_on_cuda_matches_cpu():
    torch.manual_seed(4)
    model = build_model(tiny_config()).eval()
    image = np.random.default_rng(0).integers(0, 255, (64, 96, 3), dtype=np.uint8)
    cpu = model.predict(image, 0.0)[0]
    gpu = model.cuda().predict(image, 0.0)[0]
    assert np.allclose(cpu[0].t, gpu[0].t, atol=1e-4)


def test_config_validation_names_the_problem():
    with pytest.raises(ValueError, match="backbone must be one of"):
        T6DConfig(backbone="vgg16")
    with pytest.raises(ValueError, match="obj_ids has 2 entries"):
        T6DConfig(num_classes=3, obj_ids=(1, 2))
    with pytest.raises(ValueError, match="unknown T6DConfig fields"):
        T6DConfig.from_dict({"num_classes": 3, "nun_queries": 5})


def test_predict_resizes_to_the_configured_input_size_and_reports_original_pixels():
    torch.manual_seed(5)
    model = build_model(tiny_config(input_size=(48, 64))).eval()
    image = np.random.default_rng(2).integers(0, 255, (96, 128, 3), dtype=np.uint8)
    big = model.predict(image, 0.0)[0]
    with torch.inference_mode():
        small_input = torch.nn.functional.interpolate(torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255,
                                                      size=(48, 64), mode="bilinear", antialias=True)
        out = model(model.normalize(small_input))
    best = out.logits.softmax(-1)[0, :, :-1].max(-1).values.argmax()
    assert np.allclose(big[0].t, out.translation[0, best].numpy(), atol=1e-5)
    assert big[0].box_xyxy[2] <= 128 + 1 and big[0].box_xyxy[3] <= 96 + 1


def test_trainable_batch_norm_option_keeps_torchvision_names_and_learns_statistics():
    torch.manual_seed(6)
    frozen = build_model(tiny_config())
    batch = build_model(tiny_config(backbone_norm="batch")).train()
    bn = batch.backbone[0].body.layer2[0].bn1
    assert isinstance(bn, torch.nn.BatchNorm2d) and bn.weight.requires_grad
    assert set(frozen.state_dict()) <= set(batch.state_dict())  # same names, plus num_batches_tracked
    before = bn.running_mean.clone()
    batch(torch.randn(2, 3, 64, 96))
    assert not torch.equal(before, bn.running_mean)
    with pytest.raises(ValueError, match="backbone_norm must be"):
        T6DConfig(backbone_norm="group")
    # From scratch there is nothing pretrained to keep: the stem and layer1 train too.
    assert batch.backbone[0].body.conv1.weight.requires_grad and not frozen.backbone[0].body.conv1.weight.requires_grad


def test_pre_norm_option_normalises_before_each_sub_layer_and_after_the_encoder():
    from t6d.models.transformer import TransformerEncoderLayer

    torch.manual_seed(7)
    post = build_model(tiny_config())
    pre = build_model(tiny_config(pre_norm=True))
    assert post.transformer.encoder.norm is None and isinstance(pre.transformer.encoder.norm, torch.nn.LayerNorm)
    # Same parameter names as DETR's pre-norm model: the post-norm keys plus transformer.encoder.norm.*
    assert set(pre.state_dict()) - set(post.state_dict()) == {"transformer.encoder.norm.weight",
                                                              "transformer.encoder.norm.bias"}
    out = pre(torch.randn(2, 3, 64, 96))
    assert out.boxes.shape == (2, 6, 4) and torch.isfinite(out.logits).all()
    # A pre-norm layer keeps its input in the residual stream: with zeroed sub-layer outputs it is the identity.
    layer = TransformerEncoderLayer(16, 2, 32, 0.0, normalize_before=True).eval()
    for lin in (layer.self_attn.out_proj, layer.linear2):
        torch.nn.init.zeros_(lin.weight), torch.nn.init.zeros_(lin.bias)
    x = torch.randn(5, 1, 16) * 3
    torch.testing.assert_close(layer(x), x)


def test_group_norm_input_projection_option():
    model = build_model(tiny_config(input_proj_norm="group"))
    assert isinstance(model.input_proj[1], torch.nn.GroupNorm) and "input_proj.1.weight" in model.state_dict()
    assert "input_proj.weight" in build_model(tiny_config()).state_dict()  # DETR's key by default
    with pytest.raises(ValueError, match="input_proj_norm"):
        T6DConfig(input_proj_norm="batch")
