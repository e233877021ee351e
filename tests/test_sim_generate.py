"""``t6d generate``: BOP output, resume after a kill, no half-written scenes, workers."""

from __future__ import annotations

import json

import pytest

from sim.bop import BopDataset
from cli.main import main

_ARGS = ["--images-per-scene", "2", "--max-objects", "3", "--no-shadows", "--seed", "5"]


def _generate(out, scenes, workers=1, extra=()):
    return main(["generate", "--out", str(out), "--scenes", str(scenes), "--workers", str(workers), *_ARGS, *extra])


def test_generate_writes_a_readable_bop_dataset(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("T6D_MODELS_DIR", raising=False)
    assert _generate(tmp_path, 2) == 0
    assert "wrote 2 scenes" in capsys.readouterr().out
    for name in ("camera.json", "models/models_info.json", "models/obj_000001.ply"):
        assert (tmp_path / name).is_file()
    ds = BopDataset(tmp_path)
    assert ds.scene_ids == [0, 1] and len(ds) == 4
    record = json.loads((tmp_path / "train_synt" / "000000" / "scene_sim.json").read_text())
    assert set(record) >= {"settled", "settle_time", "fell_off", "unsettled"}


def test_a_killed_run_resumes_without_half_written_scenes(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("T6D_MODELS_DIR", raising=False)
    assert _generate(tmp_path, 1) == 0
    split = tmp_path / "train_synt"
    first = (split / "000000" / "scene_gt.json").read_text()
    stale = split / ".tmp_000001_12345"  # what a kill mid-scene leaves
    (stale / "rgb").mkdir(parents=True)
    capsys.readouterr()
    assert _generate(tmp_path, 3) == 0
    assert "wrote 2 scenes (1 already complete)" in capsys.readouterr().out
    assert not stale.exists()
    assert (split / "000000" / "scene_gt.json").read_text() == first, "finished scenes are not rewritten"
    assert sorted(p.name for p in split.iterdir()) == ["000000", "000001", "000002"]


def test_resuming_with_other_settings_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("T6D_MODELS_DIR", raising=False)
    assert _generate(tmp_path, 1) == 0
    assert main(["generate", "--out", str(tmp_path), "--scenes", "2", "--seed", "6", "--images-per-scene", "2",
                 "--max-objects", "3", "--no-shadows"]) == 2
    assert "other settings" in capsys.readouterr().err


@pytest.mark.slow
def test_two_workers_write_the_same_scenes_as_one(tmp_path, monkeypatch):
    monkeypatch.delenv("T6D_MODELS_DIR", raising=False)
    assert _generate(tmp_path / "one", 2, workers=1) == 0
    assert _generate(tmp_path / "two", 2, workers=2) == 0
    for scene in ("000000", "000001"):
        for name in ("scene_gt.json", "scene_camera.json", "scene_gt_info.json"):
            a = json.loads((tmp_path / "one" / "train_synt" / scene / name).read_text())
            b = json.loads((tmp_path / "two" / "train_synt" / scene / name).read_text())
            assert a == b, f"{scene}/{name} differs between 1 and 2 workers"
