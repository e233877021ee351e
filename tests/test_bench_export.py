"""BOP export of the benchmark's episodes and replay of a results CSV (#12 part 2)."""

import json

import cv2
import numpy as np
import pytest

from envs.outcome import OUTCOMES
from image_checks import assert_real_depth, assert_real_rgb
from sim.bop import BopDataset
from t6d.pose_table import PoseEstimate, save_bop_results


def graspable_obj_id() -> int:
    """An object the scripted grasp lifts (the stand-in tomato soup can; else the first)."""
    from benchmark.worker import available_objects, library

    ids = available_objects()
    return next((i for i in ids if "tomato_soup" in library().by_id(i).name), ids[0])



@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    from benchmark.export import export_episodes
    from benchmark.worker import available_objects

    obj_ids = [graspable_obj_id(), available_objects()[1]]
    out = tmp_path_factory.mktemp("export")
    export_episodes(out, obj_ids, [0, 1], depth_noise="kinect", rgb_noise="d435")
    return out, obj_ids, [0, 1]


def _bench(tmp_path, estimator, obj_ids, seeds, name, extra=()):
    from cli.main import main

    out = tmp_path / name
    args = ["bench", "--estimator", estimator, "--objects", ",".join(map(str, obj_ids)), "--seeds", str(len(seeds)),
            "--workers", "1", "--no-progress", "--depth-noise", "kinect", "--rgb-noise", "d435", "--out", str(out), *extra]
    assert main(args) == 0
    return [json.loads(line) for line in (out / "records.jsonl").read_text().splitlines()]


def test_the_export_is_a_bop_split_of_the_frames_an_image_reading_estimator_receives(exported, tmp_path):
    """The exported rgb, depth PNG and depth_exact are, bit for bit, what a plug-in that reads
    images receives in a live benchmark run of the same episodes (the benchmark's worker),
    and they are pictures, not blank buffers (the export once took them from the benchmark's oracle
    env, which renders none)."""
    import recording_estimator

    out, obj_ids, seeds = exported
    for name in ("camera.json", "test_targets_bop19.json", "models/models_info.json", "export_info.json"):
        assert (out / name).is_file(), name
    targets = json.loads((out / "test_targets_bop19.json").read_text())
    assert {(t["scene_id"], t["im_id"], t["obj_id"]) for t in targets} == {(o, s, o) for o in obj_ids for s in seeds}
    recording_estimator.FRAMES.clear()
    records = [r for r in _bench(tmp_path, "recording_estimator:make", obj_ids, seeds, "live") if r["kind"] == "plugin"]
    assert {r["outcome"] for r in records} <= set(OUTCOMES) and len(records) == len(obj_ids) * len(seeds)
    data = BopDataset(out, "test")
    for obj_id in obj_ids:
        scene = out / "test" / f"{obj_id:06d}"
        for name in ("scene_camera.json", "scene_gt.json", "scene_gt_info.json"):
            assert (scene / name).is_file()
        for seed in seeds:
            rgb, depth, K = recording_estimator.FRAMES[(obj_id, seed)][0]  # the episode's first frame
            image = data.image(obj_id, seed)
            assert_real_rgb(image.rgb())
            assert np.array_equal(image.rgb(), rgb)  # bit-identical
            exact = np.load(scene / "depth_exact" / f"{seed:06d}.npy")
            assert_real_depth(exact)
            assert np.array_equal(exact, depth)
            png = cv2.imread(str(image.depth_path), cv2.IMREAD_ANYDEPTH)
            assert np.array_equal(png, np.round(depth.astype(np.float64) * 1e4).astype(np.uint16))
            np.testing.assert_array_equal(image.K, K)
            assert obj_id in {o.obj_id for o in image.objects}


def test_a_csv_of_the_exports_ground_truth_replays_as_the_oracle(exported, tmp_path):
    out, obj_ids, seeds = exported
    estimates = []
    for image in BopDataset(out, "test"):
        estimates += [PoseEstimate(image.scene_id, image.im_id, o.obj_id, 1.0, o.T_cam_obj, 0.25)
                      for o in image.objects if o.px_count_visib > 0]
    csv = tmp_path / "gt.csv"
    save_bop_results(csv, estimates)
    records = _bench(tmp_path, f"oracle,bop:{csv}", obj_ids, seeds, "replay")
    by = {(r["estimator"], r["obj_id"], r["seed"]): r for r in records}
    assert len(by) == 2 * len(obj_ids) * len(seeds)
    for o in obj_ids:
        for s in seeds:
            oracle, replay = by[("oracle", o, s)], by[(f"bop:{csv}", o, s)]
            assert replay["outcome"] == oracle["outcome"], (o, s)
            assert replay["kind"] == "bop" and replay["reported_time"] == 0.25
            assert replay["trans_err_mm"] < 1e-9 and replay["rot_err_deg"] < 1e-5


def test_a_csv_of_the_noisy_oracles_poses_replays_as_the_noisy_oracle(exported, tmp_path, monkeypatch):
    from benchmark import worker as benchmark
    from t6d.estimators import Estimator

    out, obj_ids, seeds = exported
    seen: list[PoseEstimate] = []
    real = benchmark._estimator

    class Recorder(Estimator):
        def __init__(self, inner):
            self.inner, self.uses_ground_truth = inner, inner.uses_ground_truth

        def set_frame_id(self, scene_id, im_id):
            self.frame = (scene_id, im_id)

        def reset(self, seed=None):
            self.inner.reset(seed)

        def set_ground_truth(self, gt):
            self.inner.set_ground_truth(gt)

        def estimate(self, rgb, depth, K):
            dets = self.inner.estimate(rgb, depth, K)
            seen.extend(PoseEstimate.from_detection(d, *self.frame) for d in dets)
            return dets

    recorders = {}
    monkeypatch.setattr(benchmark, "_estimator",
                        lambda spec: recorders.setdefault(spec, Recorder(real(spec))) if spec.kind == "noisy"
                        else real(spec))
    noisy = _bench(tmp_path, "noisy", obj_ids, seeds, "noisy", ["--noise", "10,5"])
    monkeypatch.setattr(benchmark, "_estimator", real)
    csv = tmp_path / "noisy.csv"
    save_bop_results(csv, seen)
    replay = _bench(tmp_path, f"bop:{csv}", obj_ids, seeds, "replay_noisy")
    want = {(r["obj_id"], r["seed"]): r["outcome"] for r in noisy if r["kind"] == "noisy"}
    got = {(r["obj_id"], r["seed"]): r["outcome"] for r in replay if r["kind"] == "bop"}
    assert got == want and len(got) == len(obj_ids) * len(seeds)


def test_unusable_rows_are_named_by_line_and_the_run_stops_in_one_line(tmp_path, capsys):
    from t6d.estimators.bop_replay import BopReplayEstimator
    from cli.main import main
    from t6d.errors import BopResultsError

    eye = "1 0 0 0 1 0 0 0 1"
    csv = tmp_path / "bad.csv"
    csv.write_text("scene_id,im_id,obj_id,score,R,t,time\n"
                   f"1,0,1,0.9,{eye},0 0 800,0.1\n"
                   f"1,0,1,0.9,{eye},nan 0 800,0.1\n"
                   "1,0,1,0.9,2 0 0 0 1 0 0 0 1,0 0 800,0.1\n"
                   "1,0,1,0.9,1 0 0,0 0 800,0.1\n"
                   "1,0,1\n")
    with pytest.raises(BopResultsError) as info:
        BopReplayEstimator(csv)
    msg = str(info.value)
    assert "4 unusable rows" in msg and all(f"line {n}" in msg for n in (3, 4, 5, 6))
    assert main(["bench", "--estimator", f"bop:{csv}", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("t6d bench:") and "line 3" in err and "\n" not in err


def test_rows_of_images_outside_the_grid_are_reported(tmp_path):
    from t6d.estimators.bop_replay import BopReplayEstimator

    csv = tmp_path / "r.csv"
    csv.write_text("scene_id,im_id,obj_id,score,R,t,time\n1,0,1,0.9,1 0 0 0 1 0 0 0 1,0 0 800,-1\n"
                   "99,0,1,0.9,1 0 0 0 1 0 0 0 1,0 0 800,-1\n")
    est = BopReplayEstimator(csv)
    assert est.rows_outside({(1, 0)}) == [3]
    est.set_frame_id(2, 0)
    assert est.estimate(np.zeros((4, 4, 3), np.uint8), None, np.eye(3)) == [] and est.reported_time is None


ROUND_TRIP_FIELDS = ("outcome", "success", "score", "n_feasible_grasps", "sim_time", "detail")
ROUND_TRIP_ERRORS = ("add", "adds", "add_s", "rot_err_deg", "trans_err_mm", "trans_ray_mm", "trans_lateral_mm")


def test_t6d_eval_of_the_export_replays_as_the_live_network(exported, tmp_path):
    """export -> ``t6d eval --bop19-targets`` (a results CSV) -> ``t6d bench --estimator bop:CSV``
    gives the live ``t6d`` run's poses and outcomes on the same grid: the exported frames are
    the network's input, and eval and the estimator prepare them alike. (A tiny random network:
    the equality, not its accuracy, is the point; the shipped checkpoint's run is in the docs.)"""
    import torch

    from cli.main import main
    from t6d.checkpoint import save_model
    from t6d.models import build_model
    from tests.model_helpers import tiny_config

    out, obj_ids, seeds = exported
    torch.manual_seed(0)
    model = build_model(tiny_config(num_classes=len(obj_ids), obj_ids=tuple(obj_ids), input_size=(120, 160)))
    checkpoint = save_model(model.eval(), tmp_path / "tiny.safetensors")
    threshold = "0.2"  # some queries above it and some below: the threshold must be the same on both sides
    assert main(["eval", "--checkpoint", str(checkpoint), "--data", str(out), "--bop19-targets",
                 "--score-threshold", threshold, "--threads", "1", "--out", str(tmp_path / "eval")]) == 0
    csv = tmp_path / "eval" / f"t6d-direct_{out.name}-test.csv"
    live = _bench(tmp_path, "t6d", obj_ids, seeds, "live_t6d", ["--checkpoint", str(checkpoint),
                                                                 "--score-threshold", threshold])
    replay = _bench(tmp_path, f"bop:{csv}", obj_ids, seeds, "replay_t6d")
    want = {(r["obj_id"], r["seed"]): r for r in live if r["kind"] == "t6d"}
    got = {(r["obj_id"], r["seed"]): r for r in replay if r["kind"] == "bop"}
    assert set(got) == set(want) and len(got) == len(obj_ids) * len(seeds)
    assert any(r["outcome"] != "no_detection" for r in want.values())  # poses were compared, not only absences
    for key, w in want.items():
        g = got[key]
        assert {f: g[f] for f in ROUND_TRIP_FIELDS} == {f: w[f] for f in ROUND_TRIP_FIELDS}, key
        for f in ROUND_TRIP_ERRORS:  # t went through [mm] in the CSV: equal to round-off
            assert (g[f] is None) == (w[f] is None) and (g[f] is None or abs(g[f] - w[f]) <= 1e-6 * (1 + abs(w[f]))), (key, f)
