"""Training: the recipe's defaults, exact resume, and DDP = single process."""

import csv
import json
import os
import socket
import subprocess
import sys
from dataclasses import asdict, replace

import pytest
import torch
from safetensors import safe_open

from sim.objects import ObjectLibrary
from t6d.checkpoint import load_model, read_config
from t6d.errors import CheckpointError, T6DError
from t6d.train import BatchStream, TrainConfig, cpu_config, setup, train
from t6d.zoom import ZoomConfig

from conftest import TINY_BOP_OBJ_IDS
from model_helpers import TINY_MODEL



def tiny_train_config(root, **kw) -> TrainConfig:
    base = dict(data=str(root), obj_ids=TINY_BOP_OBJ_IDS, model=dict(TINY_MODEL), iterations=6, lr_drop=4,
                batch_size=4, micro_batch=2, workers=0, checkpoint_every=3, val_every=0, lr=1e-3, lr_backbone=1e-4)
    base.update(kw)
    return TrainConfig(**base)


def read_losses(path):
    with open(path) as f:
        return [{k: float(v) for k, v in row.items() if k != "seconds"} for row in csv.DictReader(f)]


def test_default_config_is_the_papers_recipe():
    c = TrainConfig()
    assert (c.lr, c.lr_backbone, c.weight_decay, c.batch_size) == (1e-4, 1e-5, 1e-4, 32)
    assert (c.iterations, c.lr_drop, c.clip_max_norm, c.eos_coef) == (78_000, 70_000, 0.1, 0.4)
    assert (c.pose_loss, c.pose_cost, c.multi_stage) == ("disentangled", False, False)
    cpu = cpu_config()
    assert cpu.model["backbone"] == "resnet18" and cpu.model["input_size"] == (120, 160)
    assert cpu.model["enc_layers"] == 0 and cpu.pretrain_iterations == 600 and (cpu.iterations, cpu.lr_drop) == (2500, 2125)


def test_batch_stream_covers_every_item_once_per_epoch_and_is_reproducible():
    a, b = BatchStream(10, 4, seed=3), BatchStream(10, 4, seed=3)
    first = [i for it in range(5) for i, _ in a.batch(it)]  # 20 positions = 2 epochs
    assert sorted(first[:10]) == list(range(10)) and sorted(first[10:]) == list(range(10))
    assert a.batch(3) == b.batch(3) and [e for _, e in a.batch(4)] == [1, 1, 1, 1]


@pytest.mark.slow
def test_resumed_run_continues_the_loss_curve_exactly(tiny_bop_dataset, tmp_path):
    root, _ = tiny_bop_dataset
    model = dict(TINY_MODEL, dropout=0.1)  # dropout draws from the RNG state that must be restored
    config = tiny_train_config(root, model=model, augment=True)
    train(config, tmp_path / "straight", progress=False)
    train(config, tmp_path / "resumed", progress=False, stop_at=3)
    assert len(read_losses(tmp_path / "resumed" / "losses.csv")) == 3
    with open(tmp_path / "resumed" / "losses.csv", "a") as f:  # logged after the checkpoint, then killed
        f.write("4,0.001,1.0" + ",0.5" * (len(read_losses(tmp_path / "straight" / "losses.csv")[0]) - 2) + "\n")
    train(config, tmp_path / "resumed", progress=False, resume=True)
    straight = read_losses(tmp_path / "straight" / "losses.csv")
    resumed = read_losses(tmp_path / "resumed" / "losses.csv")
    assert [r["iteration"] for r in resumed] == [1, 2, 3, 4, 5, 6]
    for a, b in zip(straight, resumed):
        for key in a:
            assert a[key] == pytest.approx(b[key], rel=1e-6, abs=1e-7), (a["iteration"], key)
    assert straight[-1]["lr"] == pytest.approx(1e-4)  # x 0.1 after lr_drop
    m1, m2 = load_model(tmp_path / "straight" / "model.safetensors"), load_model(tmp_path / "resumed" / "model.safetensors")
    for (k, p), q in zip(m1.state_dict().items(), m2.state_dict().values()):
        assert torch.allclose(p, q, atol=1e-6), k


def test_resume_refuses_another_configuration(tiny_bop_dataset, tmp_path):
    root, _ = tiny_bop_dataset
    config = tiny_train_config(root, iterations=2)
    train(config, tmp_path, progress=False, stop_at=1)
    with pytest.raises(CheckpointError, match="another training configuration"):
        train(replace(config, lr=5e-4), tmp_path, progress=False, resume=True)
    with pytest.raises(CheckpointError, match="nothing to resume from"):
        train(config, tmp_path / "empty", progress=False, resume=True)


def test_gradient_accumulation_equals_one_big_batch(tiny_bop_dataset, tmp_path):
    root, _ = tiny_bop_dataset
    big = tiny_train_config(root, iterations=2, micro_batch=4, augment=False)
    train(big, tmp_path / "big", progress=False)
    train(replace(big, micro_batch=1), tmp_path / "accumulated", progress=False)
    a, b = read_losses(tmp_path / "big" / "losses.csv"), read_losses(tmp_path / "accumulated" / "losses.csv")
    for ra, rb in zip(a, b):
        assert ra["loss"] == pytest.approx(rb["loss"], rel=1e-5)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_process_ddp_equals_single_process_with_the_same_global_batch(tiny_bop_dataset, tmp_path):
    root, _ = tiny_bop_dataset
    config = tiny_train_config(root, iterations=3, batch_size=4, micro_batch=2, augment=True, checkpoint_every=3)
    train(config, tmp_path / "single", progress=False)
    config_file = tmp_path / "config.json"
    config_file.write_text(json.dumps(config.to_dict()))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--nnodes", "1",
                    "--master_addr", "127.0.0.1", "--master_port", str(_free_port()),
                    "-m", "cli.train", "--data", str(root), "--out", str(tmp_path / "ddp"),
                    "--config", str(config_file), "--threads", "1"],
                   check=True, env=env, timeout=600, capture_output=True)
    single = read_losses(tmp_path / "single" / "losses.csv")
    ddp = read_losses(tmp_path / "ddp" / "losses.csv")
    assert len(ddp) == 3
    for a, b in zip(single, ddp):
        assert a["loss"] == pytest.approx(b["loss"], rel=1e-4)
    m1, m2 = load_model(tmp_path / "single" / "model.safetensors"), load_model(tmp_path / "ddp" / "model.safetensors")
    for (k, p), q in zip(m1.state_dict().items(), m2.state_dict().values()):
        assert torch.allclose(p, q, atol=1e-4), k


def test_criterion_model_points_follow_the_class_labels_of_an_unsorted_object_list(tiny_bop_dataset):
    """Class label i is ``obj_ids[i]`` for the dataset and the model; the criterion must pair label i with
    that object's model points and symmetry flag too (it sorted them by obj_id, so with ``--objects 6,1,3``
    the rotation and point-matching losses of every object were computed on another object's points)."""
    root, _ = tiny_bop_dataset
    obj_ids = (TINY_BOP_OBJ_IDS[2], TINY_BOP_OBJ_IDS[0], TINY_BOP_OBJ_IDS[1])  # not sorted
    run = setup(tiny_train_config(root, obj_ids=obj_ids), torch.device("cpu"))
    library = ObjectLibrary.load(root)
    assert run.model_config.obj_ids == obj_ids
    assert run.train_set.obj_ids == obj_ids
    for label, obj_id in enumerate(obj_ids):
        obj = library.by_id(obj_id)
        assert torch.allclose(run.criterion.points[label].double(), torch.from_numpy(obj.points), atol=1e-6), obj_id
        assert bool(run.criterion.symmetric[label]) == obj.symmetric


def test_the_coordinate_task_trains_beside_the_network_and_leaves_its_checkpoint_as_it_was(tiny_bop_dataset, tmp_path):
    """``weight_coords``: the dense coordinate loss is logged and weighted, accumulates over
    micro-batches like the other terms, resumes exactly, and its head is not in model.safetensors."""
    root, _ = tiny_bop_dataset
    big = tiny_train_config(root, iterations=2, micro_batch=4, augment=False, weight_coords=2.0)
    train(big, tmp_path / "big", progress=False)
    train(replace(big, micro_batch=1), tmp_path / "accumulated", progress=False)
    a, b = read_losses(tmp_path / "big" / "losses.csv"), read_losses(tmp_path / "accumulated" / "losses.csv")
    for ra, rb in zip(a, b):
        assert ra["loss_coords"] > 0.05  # a fresh head is far from the coordinates
        assert ra["loss_coords"] == pytest.approx(rb["loss_coords"], rel=1e-5)
        assert ra["loss"] == pytest.approx(rb["loss"], rel=1e-5)
    plain = tiny_train_config(root, iterations=2, micro_batch=4, augment=False)
    train(plain, tmp_path / "plain", progress=False)
    p = read_losses(tmp_path / "plain" / "losses.csv")[0]
    assert "loss_coords" not in p
    # the first step's loss is the plain one plus the weighted coordinate term
    assert a[0]["loss"] == pytest.approx(p["loss"] + 2.0 * a[0]["loss_coords"], rel=1e-5)
    keys = [set(safe_open(str(tmp_path / name / "model.safetensors"), "pt").keys()) for name in ("big", "plain")]
    assert keys[0] == keys[1]

    config = replace(big, iterations=4, checkpoint_every=2)
    train(config, tmp_path / "straight", progress=False)
    train(config, tmp_path / "resumed", progress=False, stop_at=2)
    train(config, tmp_path / "resumed", progress=False, resume=True)
    straight, resumed = (read_losses(tmp_path / name / "losses.csv") for name in ("straight", "resumed"))
    assert [r["iteration"] for r in resumed] == [1, 2, 3, 4]
    for ra, rb in zip(straight, resumed):
        assert ra["loss_coords"] == pytest.approx(rb["loss_coords"], rel=1e-6, abs=1e-7)
        assert ra["loss"] == pytest.approx(rb["loss"], rel=1e-6, abs=1e-7)
    with pytest.raises(Exception, match="weight_coords must be >= 0"):
        train(replace(big, weight_coords=-1.0), tmp_path / "bad", progress=False)


@pytest.mark.parametrize("field, term", [("weight_rot6d", "loss_rot6d"), ("weight_depth", "loss_depth")])
def test_an_optional_pose_term_is_logged_and_weighted_for_every_decoder_layer(tiny_bop_dataset, tmp_path, field, term):
    """``weight_rot6d`` / ``weight_depth``: the term and its auxiliary layers' copies in losses.csv,
    the total the plain run's plus their weighted sum; none without it; a negative weight refused."""
    root, _ = tiny_bop_dataset
    plain = tiny_train_config(root, iterations=1, micro_batch=4, augment=False)
    train(plain, tmp_path / "plain", progress=False)
    train(replace(plain, **{field: 3.0}), tmp_path / "with", progress=False)
    p, r = read_losses(tmp_path / "plain" / "losses.csv")[0], read_losses(tmp_path / "with" / "losses.csv")[0]
    assert not any(k.startswith(term) for k in p)
    terms = [k for k in r if k.startswith(term)]
    assert len(terms) == TINY_MODEL["dec_layers"] and r[term] > 0.01  # a fresh head is far off
    assert r["loss"] == pytest.approx(p["loss"] + 3.0 * sum(r[k] for k in terms), rel=1e-5)
    for bad_field, bad_term in ((field, term), ("weight_rot", "loss_rot"), ("weight_trans", "loss_trans")):
        with pytest.raises(T6DError, match=f"TrainConfig: the weight of {bad_term} must be >= 0, found -1.0"):
            train(replace(plain, **{bad_field: -1.0}), tmp_path / "bad", progress=False)


def test_a_checkpoint_records_the_zoom_crops_it_was_trained_on_and_no_crops_without_them(tiny_bop_dataset, tmp_path):
    """``t6d.train`` writes the run's crops (``zoom_probability`` > 0) into the model's config,
    which ``t6d+zoom`` then crops as; a run without crops writes none, even from a config that
    claims some (a continuation without crops drifts from them). Crops and the dense-coordinate
    loss train together (a zoomed item's coordinates are its crop's)."""
    root, _ = tiny_bop_dataset
    model = dict(TINY_MODEL, input_size=[96, 128])
    zoomed = tiny_train_config(root, iterations=1, micro_batch=4, model=model, zoom_probability=0.5,
                               zoom={"share": 0.5}, weight_coords=2.0)
    train(zoomed, tmp_path / "zoomed", progress=False)
    assert read_losses(tmp_path / "zoomed" / "losses.csv")[0]["loss_coords"] > 0
    assert read_config(tmp_path / "zoomed" / "model.safetensors").zoom_crops == asdict(ZoomConfig(share=0.5))
    plain = replace(zoomed, zoom_probability=0.0, model=dict(model, zoom_crops=asdict(ZoomConfig())))
    train(plain, tmp_path / "plain", progress=False)
    assert read_config(tmp_path / "plain" / "model.safetensors").zoom_crops == {}


def _float_state(path):
    return {k: v.double() if v.is_floating_point() else v for k, v in load_model(path).state_dict().items()}


def test_the_saved_model_is_the_normalised_moving_average_of_the_iterates_and_resumes_exactly(tiny_bop_dataset, tmp_path):
    """``ema_decay``: training itself is unchanged (the last iterate is the plain run's model),
    model.safetensors is sum_k d^(t-k) w_k / sum_k d^(t-k) over the iterates w_1 .. w_t (integer
    buffers the newest), a killed and resumed run saves the same average, and a decay outside
    [0, 1) is refused in one line."""
    root, _ = tiny_bop_dataset
    plain = tiny_train_config(root, iterations=3, augment=False, checkpoint_every=1)
    iterates = []
    for k in (1, 2, 3):  # w_k: the plain run's model after iteration k
        train(plain, tmp_path / "plain", progress=False, stop_at=k, resume=k > 1)
        iterates.append(_float_state(tmp_path / "plain" / "model.safetensors"))
    decay = 0.5
    averaged = replace(plain, ema_decay=decay)
    train(averaged, tmp_path / "ema", progress=False)
    last = _float_state(tmp_path / "ema" / "model_last_iterate.safetensors")
    ema = _float_state(tmp_path / "ema" / "model.safetensors")
    weights = [decay**2, decay, 1.0]
    moved = 0
    for key, w3 in iterates[-1].items():
        assert torch.allclose(last[key], w3, atol=1e-7), key
        if not w3.is_floating_point():
            assert torch.equal(ema[key], w3), key
            continue
        expected = sum(w * it[key] for w, it in zip(weights, iterates)) / sum(weights)
        assert torch.allclose(ema[key], expected, atol=1e-6), key
        moved += not torch.allclose(ema[key], w3, atol=1e-6)
    assert moved > 10  # the average is not the last iterate
    assert not (tmp_path / "plain" / "model_last_iterate.safetensors").exists()

    train(averaged, tmp_path / "resumed", progress=False, stop_at=2)
    train(averaged, tmp_path / "resumed", progress=False, resume=True)
    resumed = _float_state(tmp_path / "resumed" / "model.safetensors")
    for key, value in ema.items():
        assert torch.allclose(resumed[key], value, atol=1e-7), key
    for bad in (1.0, -0.1, float("nan")):
        with pytest.raises(T6DError, match=r"TrainConfig: ema_decay must be in \[0, 1\) \(0 = off\)"):
            train(replace(plain, ema_decay=bad), tmp_path / "bad", progress=False)


def test_a_run_on_more_objects_starts_from_a_checkpoint_of_fewer_keeping_each_known_objects_class_row(
        tiny_bop_dataset, tmp_path):
    """--init-model with a checkpoint of other objects (the 5-object one starting the 21-object
    run): every weight carries over; the class head's last layer is re-laid by object id, the
    'no object' row last, and an object the checkpoint never saw starts from the fresh init."""
    root, _ = tiny_bop_dataset
    a, b, c = TINY_BOP_OBJ_IDS
    train(tiny_train_config(root, obj_ids=(a, b), iterations=2, checkpoint_every=2), tmp_path / "two", progress=False)
    source = load_model(tmp_path / "two" / "model.safetensors").state_dict()
    run = setup(tiny_train_config(root, obj_ids=(c, b, a), init_model=str(tmp_path / "two" / "model.safetensors")),
                torch.device("cpu"))
    own = run.model.state_dict()
    last = max(int(k.split(".")[2]) for k in own if k.startswith("class_embed.layers."))
    for kind in ("weight", "bias"):
        key = f"class_embed.layers.{last}.{kind}"
        old, new = source[key], own[key]
        assert new.shape[0] == 4 and old.shape[0] == 3
        assert torch.equal(new[1], old[1]) and torch.equal(new[2], old[0]) and torch.equal(new[3], old[2])
        assert not any(torch.equal(new[0], row) for row in old)  # object c: never seen, fresh
    for key, value in source.items():
        if not key.startswith(f"class_embed.layers.{last}.") and not key.endswith("num_batches_tracked"):
            assert torch.equal(own[key], value), key


def test_a_21_class_model_laid_out_from_a_5_object_checkpoint_saves_and_reloads(tmp_path):
    from t6d.checkpoint import carry_class_rows, save_model
    from t6d.models import build_model

    from model_helpers import tiny_config

    five = build_model(tiny_config(num_classes=5, obj_ids=(4, 5, 10, 14, 21)))
    all21 = build_model(tiny_config(num_classes=21, obj_ids=tuple(range(21, 0, -1))))  # unsorted on purpose
    all21.load_state_dict(carry_class_rows(five.state_dict(), five.config.obj_ids, all21))
    save_model(all21, tmp_path / "m.safetensors")
    back = load_model(tmp_path / "m.safetensors")
    assert back.config.obj_ids == tuple(range(21, 0, -1)) and back.config.num_classes == 21
    bias5, bias21 = five.class_embed.layers[-1].bias, back.class_embed.layers[-1].bias
    for k, obj_id in enumerate((4, 5, 10, 14, 21)):
        assert torch.equal(bias21[21 - obj_id], bias5[k])
    with pytest.raises(CheckpointError, match="rows"):
        carry_class_rows(five.state_dict(), (4, 5, 10), all21)
