"""The T6D-Direct checkpoint shipped in the package: it loads, predicts, and is used by
``t6d bench --estimator t6d`` only for the objects it knows."""

from __future__ import annotations

import numpy as np
import pytest

from t6d.errors import CheckpointError
from t6d.shipped import shipped_card, shipped_checkpoint_for, shipped_paths


def test_the_shipped_checkpoint_loads_and_predicts():
    from t6d.checkpoint import load_model

    ckpt, card_path = shipped_paths()
    assert ckpt.is_file() and card_path.is_file(), "the package ships its checkpoint and model card"
    assert ckpt.stat().st_size <= 25 * 2**20
    card = shipped_card()
    model = load_model(ckpt).eval()
    assert sorted(model.config.obj_ids) == sorted(int(k) for k in card["objects"])
    rgb = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    import torch

    with torch.inference_mode():
        (dets,) = model.predict(rgb, 0.0)
    assert len(dets) == model.config.num_queries
    for d in dets:
        assert d.obj_id in model.config.obj_ids and 0.0 <= d.score <= 1.0
        assert np.all(np.isfinite(d.T_cam_obj.t)) and np.allclose(d.T_cam_obj.R @ d.T_cam_obj.R.T, np.eye(3), atol=1e-5)


def test_the_shipped_checkpoint_is_refused_for_other_objects(standin_library):
    card = shipped_card()
    known = {int(k): v for k, v in card["objects"].items()}
    assert shipped_checkpoint_for(known) == shipped_paths()[0]
    with pytest.raises(CheckpointError, match="knows") as e:
        # the same BOP ids, but the stand-in primitives
        shipped_checkpoint_for({i: standin_library.by_id(i).name for i in known if i in standin_library})
    assert "\n" not in str(e.value)


def test_bench_t6d_without_checkpoint_on_standins_is_one_line(tmp_path, monkeypatch, capsys):
    from t6d.cli import main

    monkeypatch.delenv("T6D_MODELS_DIR", raising=False)
    assert main(["bench", "--estimator", "t6d", "--objects", "4", "--seeds", "1", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("t6d bench:") and "shipped" in err and len(err.splitlines()) == 1
