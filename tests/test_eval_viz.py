"""``t6d eval`` and ``t6d viz`` on a tiny trained model and dataset."""

import dataclasses
import json

import cv2
import numpy as np
import pytest
import torch

from t6d.attention import attention_maps
from t6d.checkpoint import save_model
from cli.main import main
from t6d.models import build_model
from t6d.pose_table import load_bop_results
from t6d.zoom import ZoomConfig

from conftest import TINY_BOP_OBJ_IDS
from model_helpers import tiny_config


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    model = build_model(tiny_config(obj_ids=TINY_BOP_OBJ_IDS))
    return save_model(model, tmp_path_factory.mktemp("ckpt") / "model.safetensors")


def test_eval_writes_the_table_bop_csv_and_timing(tiny_bop_dataset, tiny_checkpoint, tmp_path, capsys):
    root, split = tiny_bop_dataset
    assert main(["eval", "--checkpoint", str(tiny_checkpoint), "--data", str(root), "--split", split,
                 "--score-threshold", "0.0", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| Object | AUC of ADD-S | AUC of ADD(-S) |" in out and "MEAN" in out and "ms/image" in out
    assert "| Object | along the ray [mm] | across it [mm] | rotation [deg] | detected |" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["images"] == 6 and 0 <= summary["auc_adds"] <= 1 and summary["seconds_per_image"] > 0
    every = summary["median_errors"]["all"]  # an untrained model: some objects get no detection of their class
    assert 0 < every["with_pose"] <= every["instances"] == 18
    assert every["median_ray_mm"] >= 0 and every["median_lateral_mm"] >= 0 and every["median_rot_err_deg"] >= 0
    assert set(summary["median_errors"]) == {str(i) for i in TINY_BOP_OBJ_IDS} | {"all"}
    assert (tmp_path / "median_errors.md").read_text().startswith("| Object | along the ray [mm] |")
    bop_csv = next(tmp_path.glob("t6d-direct_*-train_synt.csv"))
    estimates = load_bop_results(bop_csv)
    assert estimates and {e.obj_id for e in estimates} <= set(TINY_BOP_OBJ_IDS)
    assert (tmp_path / "table.csv").read_text().splitlines()[0].startswith("obj_id,object,")
    visibility = summary["visibility"]  # the generator writes scene_gt_info.json
    assert sum(b["instances"] for b in visibility["bins"]) == 18 and visibility["frames"] == 6
    assert "Against the visible fraction:" in out and (tmp_path / "visibility.md").is_file()


def test_eval_zoom_runs_the_estimators_zoom_pass_on_each_full_size_image(tiny_bop_dataset, tmp_path, capsys):
    """``t6d eval --zoom`` scores what ``t6d+zoom`` answers in the benchmark: the estimator on the
    file's image and K; its poses are the crops' (they differ from the one pass's), its boxes and
    scores the first pass's."""
    from t6d.dataset import BopPoseDataset
    from t6d.estimators.network import T6DEstimator

    root, split = tiny_bop_dataset
    torch.manual_seed(1)
    model = build_model(tiny_config(obj_ids=TINY_BOP_OBJ_IDS, input_size=(96, 128),
                                    zoom_crops=dataclasses.asdict(ZoomConfig())))
    checkpoint = save_model(model, tmp_path / "model.safetensors")
    rows = {}
    for name, flags in (("zoom", ["--zoom"]), ("one", [])):
        assert main(["eval", "--checkpoint", str(checkpoint), "--data", str(root), "--split", split,
                     "--score-threshold", "0.0", "--out", str(tmp_path / name), *flags]) == 0
        assert json.loads((tmp_path / name / "summary.json").read_text())["zoom"] == bool(flags)
        rows[name] = load_bop_results(next((tmp_path / name).glob("t6d-direct_*.csv")))
    dataset = BopPoseDataset(root, split, TINY_BOP_OBJ_IDS, 0.0, (96, 128))
    item = dataset.items[0]
    direct = T6DEstimator(model, score_threshold=0.0, num_threads=None, zoom=True).estimate(dataset.rgb(0), None, item.K)
    zoomed = [e for e in rows["zoom"] if (e.scene_id, e.im_id) == (item.scene_id, item.im_id)]
    one = [e for e in rows["one"] if (e.scene_id, e.im_id) == (item.scene_id, item.im_id)]
    assert len(direct) == len(zoomed) == len(one) == 6
    for d, z, o in zip(direct, zoomed, one):
        assert (z.obj_id, z.score) == (d.obj_id, pytest.approx(d.score, abs=1e-6)) and o.obj_id == d.obj_id
        np.testing.assert_allclose(z.T_cam_obj.t, d.T_cam_obj.t, atol=1e-4)
    assert max(np.abs(z.T_cam_obj.t - o.T_cam_obj.t).max() for z, o in zip(zoomed, one)) > 1e-3


def test_eval_zoom_refuses_a_checkpoint_never_trained_on_crops(tiny_bop_dataset, tmp_path, capsys):
    """A checkpoint saved without zoom crops (its config's ``zoom_crops`` empty, as ``t6d train``
    writes it with ``zoom_probability`` 0) gets one line from ``t6d eval --zoom`` and no output."""
    root, split = tiny_bop_dataset
    checkpoint = save_model(build_model(tiny_config(obj_ids=TINY_BOP_OBJ_IDS, input_size=(96, 128))),
                            tmp_path / "model.safetensors")
    assert main(["eval", "--checkpoint", str(checkpoint), "--data", str(root), "--split", split, "--zoom",
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("t6d eval: the zoom-in pass (t6d+zoom) needs a model trained on zoom crops")
    assert not (tmp_path / "out").exists()


def test_eval_zoom_needs_a_model_with_an_input_size(tiny_bop_dataset, tiny_checkpoint, capsys):
    root, split = tiny_bop_dataset
    assert main(["eval", "--checkpoint", str(tiny_checkpoint), "--data", str(root), "--split", split, "--zoom"]) == 2
    assert "t6d eval: the zoom-in pass needs a model with an input_size" in capsys.readouterr().err


def test_eval_reports_a_missing_split_without_a_traceback(tiny_bop_dataset, tiny_checkpoint, capsys):
    root, _ = tiny_bop_dataset
    assert main(["eval", "--checkpoint", str(tiny_checkpoint), "--data", str(root), "--split", "nope"]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.parametrize("text", ['{"model": "t6d"}', "not a checkpoint at all"])
def test_eval_names_a_file_that_is_not_a_checkpoint_in_one_line(tiny_bop_dataset, tmp_path, capsys, text):
    """A JSON file, or any other, as --checkpoint: one line naming it and what a checkpoint is, not
    torch's unpickling advice."""
    root, split = tiny_bop_dataset
    bogus = tmp_path / "results.json"
    bogus.write_text(text)
    assert main(["eval", "--checkpoint", str(bogus), "--data", str(root), "--split", split]) == 2
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err] and str(bogus) in err
    assert ".safetensors file written by t6d train" in err and "weights_only" not in err


def test_attention_maps_cover_every_detection_and_reference_pixel(tiny_checkpoint):
    from t6d.checkpoint import load_model

    model = load_model(tiny_checkpoint)
    image = np.random.default_rng(0).integers(0, 255, (96, 128, 3), dtype=np.uint8)
    dets, decoder, encoder = attention_maps(model, image, [(10, 10), (100, 50)], score_threshold=0.0)
    assert len(dets) == decoder.shape[0] == 6
    assert decoder.shape[1:] == encoder.shape[1:] == (3, 4)  # 96/32 x 128/32
    assert encoder.shape[0] == 2 and decoder.min() >= 0 and decoder.max() <= 1
    # The flags are reset: a normal forward keeps no attention.
    assert model.transformer.decoder.layers[-1].attention is None


def test_viz_writes_one_png_per_detection_and_reference_pixel(tiny_checkpoint, tmp_path):
    image = tmp_path / "scene.png"
    cv2.imwrite(str(image), np.random.default_rng(1).integers(0, 255, (96, 128, 3), dtype=np.uint8))
    assert main(["viz", "--checkpoint", str(tiny_checkpoint), "--image", str(image), "--out", str(tmp_path / "viz"),
                 "--score-threshold", "0.0"]) == 0
    pngs = sorted(p.name for p in (tmp_path / "viz").glob("*.png"))
    assert sum(p.startswith("det_") for p in pngs) == 6 and sum(p.startswith("enc_") for p in pngs) == 3


def test_attention_maps_of_a_model_without_encoder(tmp_path):
    torch.manual_seed(0)
    model = build_model(tiny_config(obj_ids=TINY_BOP_OBJ_IDS, enc_layers=0))
    image = np.random.default_rng(0).integers(0, 255, (96, 128, 3), dtype=np.uint8)
    dets, decoder, encoder = attention_maps(model, image, [(10, 10)], score_threshold=0.0)
    assert len(dets) == decoder.shape[0] == 6 and encoder.shape == (0, 3, 4)
    path = tmp_path / "scene.png"
    cv2.imwrite(str(path), image)
    ckpt = save_model(model, tmp_path / "m.safetensors")
    assert main(["viz", "--checkpoint", str(ckpt), "--image", str(path), "--out", str(tmp_path / "viz"),
                 "--score-threshold", "0.0"]) == 0
    assert not list((tmp_path / "viz").glob("enc_*.png")) and len(list((tmp_path / "viz").glob("det_*.png"))) == 6
