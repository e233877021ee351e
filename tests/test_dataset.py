"""The BOP-format training dataset, on a small dataset written by sim's generator."""

import json

import numpy as np
import pytest
import torch

from sim.bop import BopDataset
from t6d.dataset import BopPoseDataset, DatasetError, Photometric, collate, read_bop19_targets, read_keyframes
from t6d.models.t6d_direct import IMAGENET_MEAN, IMAGENET_STD
from t6d.zoom import ZoomConfig, crop_around

from conftest import TINY_BOP_OBJ_IDS


def test_items_carry_normalised_images_and_targets_in_metres(tiny_bop_dataset):
    root, split = tiny_bop_dataset
    ds = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, min_visib_fract=0.0)
    bop = BopDataset(root, split)
    assert len(ds) == len(bop) == 6
    image, target, (scene_id, im_id) = ds[0]
    assert image.shape == (3, 120, 160) and image.dtype == torch.float32
    # Undo the ImageNet normalisation: the file's pixels come back.
    raw = bop.image(scene_id, im_id).rgb().astype(np.float32) / 255
    back = image * torch.tensor(IMAGENET_STD)[:, None, None] + torch.tensor(IMAGENET_MEAN)[:, None, None]
    assert torch.allclose(back.permute(1, 2, 0), torch.from_numpy(raw), atol=1e-5)
    gts = [o for o in bop.image(scene_id, im_id).objects if o.bbox_visib[2] >= 0]  # -1: not visible
    assert len(target.labels) == len(gts)
    for k, gt in enumerate(gts):
        assert TINY_BOP_OBJ_IDS[target.labels[k]] == gt.obj_id
        assert np.allclose(target.translation[k].numpy(), gt.T_cam_obj.t, atol=1e-6)  # metres
        assert np.allclose(target.rotation[k].numpy(), gt.T_cam_obj.R, atol=1e-6)
        x, y, w, h = gt.bbox_visib  # BOP: w = x_max - x_min; the box spans [x, x + w + 1) in pixel edges
        assert np.allclose(target.boxes[k].numpy(), [(x + (w + 1) / 2) / 160, (y + (h + 1) / 2) / 120,
                                                     (w + 1) / 160, (h + 1) / 120], atol=1e-6)
    assert ((target.boxes >= 0) & (target.boxes <= 1)).all()


def test_low_visibility_objects_and_foreign_classes_are_filtered(tiny_bop_dataset):
    root, split = tiny_bop_dataset
    fractions = sorted(o.visib_fract for im in BopDataset(root, split) for o in im.objects)
    threshold = fractions[len(fractions) // 3] + 1e-6  # drops about a third of the objects
    strict = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, min_visib_fract=threshold)
    assert sum(len(it.labels) for it in strict.items) == sum(f >= threshold for f in fractions) < len(fractions)
    only_one = BopPoseDataset(root, split, (TINY_BOP_OBJ_IDS[0],), min_visib_fract=0.0)
    expected = sum(o.obj_id == TINY_BOP_OBJ_IDS[0] for im in BopDataset(root, split) for o in im.objects)
    assert sum(len(it.labels) for it in only_one.items) == expected < len(fractions)
    assert all((it.labels == 0).all() for it in only_one.items)


def test_resizing_keeps_normalised_boxes_and_poses(tiny_bop_dataset):
    root, split = tiny_bop_dataset
    native = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS)
    half = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, input_size=(60, 80))
    (_, ta, _), (b, tb, _) = native[1], half[1]
    assert b.shape == (3, 60, 80)
    assert torch.equal(ta.boxes, tb.boxes) and torch.equal(ta.translation, tb.translation)


def test_photometric_augmentation_is_seeded_and_changes_only_colours(tiny_bop_dataset):
    root, split = tiny_bop_dataset
    aug = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, augment=Photometric(), seed=3)
    plain = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS)
    x1, t1, _ = aug[2]
    x2, _, _ = aug[2]
    assert torch.equal(x1, x2)  # same (seed, epoch, index) -> same image, whichever worker
    assert not torch.equal(x1, plain[2][0])
    assert torch.equal(t1.boxes, plain[2][1].boxes)
    aug.set_epoch(1)
    assert not torch.equal(aug[2][0], x1)


def test_loader_with_workers_batches_the_same_items(tiny_bop_dataset):
    root, split = tiny_bop_dataset
    ds = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, augment=Photometric(), seed=1)
    kw = dict(batch_size=3, shuffle=False, collate_fn=collate)
    serial = list(torch.utils.data.DataLoader(ds, num_workers=0, **kw))
    parallel = list(torch.utils.data.DataLoader(ds, num_workers=2, **kw))
    for (xa, ta, ka), (xb, tb, kb) in zip(serial, parallel):
        assert ka == kb and torch.equal(xa, xb)
        assert all(torch.equal(p.labels, q.labels) for p, q in zip(ta, tb))


def test_image_lists_select_keyframes_and_bop19_targets(tiny_bop_dataset, tmp_path):
    root, split = tiny_bop_dataset
    keyframes = tmp_path / "keyframe.txt"
    keyframes.write_text("0000/000000\n0002/000001\n")
    ds = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, images=read_keyframes(keyframes))
    assert sorted((it.scene_id, it.im_id) for it in ds.items) == [(0, 0), (2, 1)]
    targets = tmp_path / "test_targets_bop19.json"
    targets.write_text(json.dumps([{"im_id": 1, "inst_count": 1, "obj_id": 1, "scene_id": 1}]))
    assert read_bop19_targets(targets) == {(1, 1)}


def test_bad_lists_and_folders_are_named_in_the_error(tiny_bop_dataset, tmp_path):
    root, split = tiny_bop_dataset
    bad = tmp_path / "keyframe.txt"
    bad.write_text("0048-000001\n")
    with pytest.raises(DatasetError, match=r"keyframe.txt:1: expected 'scene/frame'"):
        read_keyframes(bad)
    with pytest.raises(DatasetError, match="BOP targets file not found"):
        read_bop19_targets(tmp_path / "missing.json")
    with pytest.raises(DatasetError, match="no images from the given image list"):
        BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, images={(99, 99)})
    with pytest.raises(Exception, match="does not exist"):
        BopPoseDataset(tmp_path, "train_synt", TINY_BOP_OBJ_IDS)


def _model_bounds(obj_ids):
    from sim.objects import ObjectLibrary

    library = ObjectLibrary.standins()
    return np.stack([library.by_id(i).mesh.bounds for i in obj_ids])


def test_dense_object_coordinates_lift_each_cell_back_onto_its_pixels(tiny_bop_dataset):
    """The coordinate targets, taken back through the ground-truth pose and K, land on the
    cell they were made for: the model-frame point of a cell is the mean of its pixels' points."""
    root, split = tiny_bop_dataset
    bounds = _model_bounds(TINY_BOP_OBJ_IDS)
    ds = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, min_visib_fract=0.0, model_bounds=bounds)
    assert ds.coordinate_size() == (30, 40)  # a quarter of the 120 x 160 files
    errors, cells = [], 0
    for index in range(len(ds)):
        item, coords = ds.items[index], ds.object_coordinates(index)
        assert coords.shape == (4, 30, 40) and ((coords >= 0) & (coords <= 1)).all()
        assert torch.equal(ds[index][1].coords, torch.from_numpy(coords))
        v, u = np.nonzero(coords[3])
        cells += len(u)
        mask = ds.label_map(index).numpy()  # which object each pixel shows
        for k, label in enumerate(item.labels):
            lo, hi = bounds[label]
            X = coords[:3, v, u].T * (hi - lo) + lo
            mine = [np.mean(mask[4 * y:4 * y + 4, 4 * x:4 * x + 4] == label + 1) > 0.5 for y, x in zip(v, u)]
            X_cam = X[mine] @ item.R[k].T + item.t[k]
            p = X_cam @ item.K.T
            centre = np.stack([4 * u[mine] + 1.5, 4 * v[mine] + 1.5], axis=1)  # the cell's centre [px]
            errors.extend(np.linalg.norm(p[:, :2] / p[:, 2:] - centre, axis=1))
    assert cells > 100
    errors = np.asarray(errors)
    assert len(errors) == cells  # every weighted cell belongs to one object
    assert np.median(errors) < 0.1 and errors.max() < 1.5  # a cell is 4 px; a partly covered cell's mean moves


def test_a_zoomed_crops_coordinates_are_where_the_crops_camera_sees_them(tiny_bop_dataset):
    """A zoomed item's coordinate targets are the crop's cells: each cell's model-frame point,
    taken through the ground-truth pose and the crop's virtual camera, lands on that cell of the
    crop (the crop enlarges, so a cell spans fewer image pixels than a full image's cell)."""
    root, split = tiny_bop_dataset
    bounds = _model_bounds(TINY_BOP_OBJ_IDS)
    size = (120, 160)
    ds = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, min_visib_fract=0.0, input_size=size, model_bounds=bounds,
                        zoom=ZoomConfig(), zoom_probability=1.0, seed=5)
    errors, zoomed = [], 0
    for index in range(len(ds)):
        item = ds.items[index]
        h, w = ds.image_size
        cx, cy, bw, bh = item.boxes[0].astype(np.float64) * [w, h, w, h]
        crop = crop_around(np.array([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2]), item.K, size, ZoomConfig())
        coords = ds.object_coordinates(index, crop)
        assert coords.shape == (4, 30, 40) and ((coords >= 0) & (coords <= 1)).all()
        assert not np.array_equal(coords, ds.object_coordinates(index))  # the crop's cells, not the image's
        v, u = np.nonzero(coords[3])
        label, R, t = item.labels[0], item.R[0].astype(np.float64), item.t[0].astype(np.float64)
        lo, hi = bounds[label]
        X_cam = (coords[:3, v, u].T * (hi - lo) + lo) @ R.T + t
        p = X_cam @ crop.K.T
        centre = np.stack([4 * u + 1.5, 4 * v + 1.5], axis=1)  # the cell's centre in crop pixels
        err = np.linalg.norm(p[:, :2] / p[:, 2:] - centre, axis=1)
        errors.extend(err[err < 8])  # the cells of the cropped-around object (others land elsewhere)
        # an item that became a crop carries that crop's coordinates, not the image's
        zoomed += int(not torch.equal(ds[index][1].coords, torch.from_numpy(ds.object_coordinates(index))))
    assert len(errors) > 100 and zoomed == len(ds)
    assert np.median(errors) < 0.3


def test_several_splits_make_one_dataset_in_order(tiny_bop_dataset, tmp_path):
    from t6d.errors import T6DError
    from t6d.train import TrainConfig

    root, split = tiny_bop_dataset
    for name in ("camera.json", "models", split):
        (tmp_path / name).symlink_to(root / name)
    (tmp_path / "train_clutter").symlink_to(root / split)
    one = BopPoseDataset(tmp_path, split, TINY_BOP_OBJ_IDS)
    both = BopPoseDataset(tmp_path, TrainConfig(train_split="train_synt, train_clutter").train_splits, TINY_BOP_OBJ_IDS)
    assert both.splits == ("train_synt", "train_clutter") and len(both) == 2 * len(one)
    assert [it.rgb_path.resolve() for it in both.items] == [it.rgb_path.resolve() for it in one.items] * 2
    assert [it.rgb_path.parts[-4] for it in both.items] == [split] * len(one) + ["train_clutter"] * len(one)
    with pytest.raises(T6DError, match="split names separated by commas"):
        TrainConfig(train_split="train_synt,").train_splits
    with pytest.raises(DatasetError, match="model_bounds must be"):
        BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, model_bounds=np.zeros((2, 2, 3)))
