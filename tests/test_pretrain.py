"""Backbone pretraining on the training masks (the cpu preset's stand-in for ImageNet weights)."""

from __future__ import annotations

import numpy as np
import torch

from sim.bop import BopDataset
from t6d.dataset import BopPoseDataset
from t6d.models import build_model
from t6d.pretrain import pretrain_backbone, segmentation_loss, soft_cell_targets

from conftest import TINY_BOP_OBJ_IDS
from model_helpers import tiny_config


def test_label_map_marks_each_visible_object_with_its_label(tiny_bop_dataset):
    root, split = tiny_bop_dataset
    ds = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS)
    image = BopDataset(root, split).image(ds.items[0].scene_id, ds.items[0].im_id)
    labels = ds.label_map(0).numpy()
    assert labels.shape == ds.image_size
    for gt in image.objects:
        if gt.obj_id in TINY_BOP_OBJ_IDS and gt.visib_fract >= 0.1:
            visible = gt.mask_visib()
            assert np.all(labels[visible] == TINY_BOP_OBJ_IDS.index(gt.obj_id) + 1)
    assert (labels == 0).sum() > 0
    resized = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, input_size=(60, 80)).label_map(0)
    assert tuple(resized.shape) == (60, 80) and set(resized.unique().tolist()) <= set(np.unique(labels).tolist())


def test_cell_targets_are_class_shares():
    labels = torch.zeros(1, 64, 64, dtype=torch.int64)
    labels[0, :32, :16] = 2  # a quarter of the top-left 32x32 cell... half of it
    t = soft_cell_targets(labels, 3, (2, 2))
    torch.testing.assert_close(t.sum(1), torch.ones(1, 2, 2))
    assert t[0, 2, 0, 0] == 0.5 and t[0, 0, 0, 0] == 0.5 and t[0, 0, 1, 1] == 1.0
    perfect = torch.log(t.clamp_min(1e-9))
    assert segmentation_loss(perfect, t) < segmentation_loss(torch.zeros_like(t), t)


def test_pretraining_trains_the_backbone_only_and_lowers_the_loss(tiny_bop_dataset):
    root, split = tiny_bop_dataset
    torch.manual_seed(0)
    model = build_model(tiny_config(backbone_norm="batch", input_size=(96, 128)))
    ds = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, input_size=(96, 128))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    losses = pretrain_backbone(model, ds, iterations=40, batch_size=6, lr=1e-3)
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:5]), losses
    after = model.state_dict()
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert changed and all(k.startswith("backbone.") for k in changed)
    assert any(k.startswith("backbone.0.body.conv1") for k in changed)  # from scratch: the whole trunk trains


def test_pretraining_reads_the_whole_augmented_image_that_its_label_map_describes(tiny_bop_dataset):
    """``full_image`` is the training item's image when the item is not zoomed (the same
    augmentation draw), and the whole image, never a zoom crop, when it is: the label map
    pretraining scores it against is the whole image's."""
    from t6d.dataset import Photometric
    from t6d.zoom import ZoomConfig

    root, split = tiny_bop_dataset
    kw = dict(min_visib_fract=0.0, input_size=(60, 80), augment=Photometric(), seed=4)
    plain = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, **kw)
    zoomed = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, zoom=ZoomConfig(), zoom_probability=1.0, **kw)
    for i, epoch in ((0, 0), (1, 3)):
        assert torch.equal(plain.full_image(i, epoch), plain[(i, epoch)][0])
        assert torch.equal(zoomed.full_image(i, epoch), plain[(i, epoch)][0])
        assert not torch.equal(zoomed[(i, epoch)][0], plain[(i, epoch)][0])  # the training item is a crop
    assert not torch.equal(plain.full_image(0, 0), plain.full_image(0, 1))  # each epoch its own draw
    assert plain.full_image(0).shape == (3, 60, 80) == (3, *plain.label_map(0).shape)
