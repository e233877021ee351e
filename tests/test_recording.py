"""Episode recordings (``t6d bench --record``, ``t6d bench show``): which episodes they are made for,
what they hold -- read back with rerun's own reader and checked against the record's values and the
frame's shape -- that they never change a record (a closed-loop ``t6d`` grid, a pile), and the
one-line answers."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rerun")

from benchmark.grid import TIMING_FIELDS as TIMES  # noqa: E402
from benchmark.grid import EpisodeSpec, EstimatorSpec  # noqa: E402
from benchmark.recording import RecordChoice, recording_path  # noqa: E402
from benchmark.scenarios.loops import ClosedLoop  # noqa: E402
from benchmark.scenarios.pile import Pile  # noqa: E402
from benchmark.scenarios.single import SingleObject  # noqa: E402

PILE_KEY = "oracle|clutter4-8:4,5,10,14,21|0|obstacles=carved"


def test_the_choice_reads_failures_all_and_keys_that_hold_commas():
    keys = [PILE_KEY, "oracle|clutter4-8:4,5,10,14,21|1|obstacles=carved", "oracle|4|0"]
    assert RecordChoice.parse("failures") == RecordChoice("failures")
    assert RecordChoice.parse("all").wants({"success": True})
    assert not RecordChoice.parse("failures").wants({"success": True}) and RecordChoice("failures").wants({"success": False})
    choice = RecordChoice.parse(f"{PILE_KEY},oracle|4|0", keys)
    assert choice.keys == {PILE_KEY, "oracle|4|0"}
    assert choice.wants({"key": PILE_KEY}) and not choice.wants({"key": keys[1]})
    with pytest.raises(ValueError, match="'oracle\\|9' is neither failures, all nor a key of this grid"):
        RecordChoice.parse("oracle|9", keys)


def _episode(spec: EpisodeSpec, record=None) -> dict:
    from benchmark import worker

    worker.init_worker(gripper="builtin", record=record)
    try:
        return worker.run_episode(spec)
    finally:
        worker.init_worker(gripper="builtin")


def _chunks(path):
    import rerun.chunk

    out: dict[str, list] = {}
    for chunk in rerun.chunk.RrdReader(str(path)).store().stream():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch().to_pydict())
    return out


def _first(chunks, entity: str, column: str):
    return np.asarray([row for c in chunks[entity] for row in c[column]][0], dtype=float).reshape(-1)


def test_a_recording_holds_the_truth_the_estimate_the_frames_and_the_outcome(tmp_path):
    """The image-reading plug-in makes the frame's RGB and depth part of the recording. The logged truth
    is the episode's (its key's scene, reset again); the logged estimate lies from it by the record's
    translation and rotation errors; the images have the frame's shape."""
    from scipy.spatial.transform import Rotation

    from benchmark import worker

    noisy = EstimatorSpec("noisy", trans_sigma_mm=10.0, rot_sigma_deg=10.0)
    spec = EpisodeSpec(noisy, SingleObject(4), 0)
    record = _episode(spec, (RecordChoice("all"), str(tmp_path)))
    chunks = _chunks(recording_path(tmp_path, spec.key))
    t_true = _first(chunks, "/world/truth", "Transform3D:translation")
    q_true = _first(chunks, "/world/truth", "Transform3D:quaternion")
    name = record["object"]
    t_est = _first(chunks, f"/world/estimates/{name}", "Transform3D:translation")
    q_est = _first(chunks, f"/world/estimates/{name}", "Transform3D:quaternion")
    assert np.linalg.norm(t_est - t_true) * 1000 == pytest.approx(record["trans_err_mm"], abs=1e-3)
    rot = (Rotation.from_quat(q_est) * Rotation.from_quat(q_true).inv()).magnitude()
    assert np.rad2deg(rot) == pytest.approx(record["rot_err_deg"], abs=1e-3)
    # the truth is the scene's: the same key's reset again
    worker.init_worker(gripper="builtin")
    env = worker.task_env(spec.depth_noise, rgb_noise=spec.rgb_noise, scene=spec.scene, motion=spec.motion, task=spec.task)
    env.reset(**spec.scene.reset_args(spec.seed))
    np.testing.assert_allclose(t_true, env.unwrapped.world.T_world_target_rest.t, atol=1e-6)
    text = chunks["/outcome"][0]["TextDocument:text"][0]
    assert record["outcome"] in str(text) and spec.key in str(text)
    assert "/world/grasp/pads" in chunks and "/world/pinch_path" in chunks and "/world/contacts/first_touch" in chunks
    assert any(p.startswith("/world/bodies/gripper") for p in chunks)


def test_the_frames_an_image_reading_estimator_received_are_recorded_with_their_shape(tmp_path, capsys):
    from bench_cli import bench_main

    code, _, err = bench_main(tmp_path, capsys, "--objects", "4", "--seeds", "1", "--estimator",
                              "recording_estimator:make", "--record", "all")
    assert code == 0, err
    path = next((tmp_path / "out" / "recordings").glob("recording_*.rrd"))  # the oracle runs too: no images
    chunks = _chunks(path)
    rgb = chunks["/world/scene_camera/image/rgb"][0]
    depth = chunks["/world/scene_camera/image/depth"][0]
    rgb_format = rgb["Image:format"][0][0]
    assert (rgb_format["width"], rgb_format["height"]) == (640, 480)
    assert np.asarray(rgb["Image:buffer"][0][0]).size == 480 * 640 * 3
    assert np.asarray(depth["DepthImage:buffer"][0][0]).size == 480 * 640 * 4  # float32 metres
    pinhole = _first(chunks, "/world/scene_camera/image", "Pinhole:resolution")
    np.testing.assert_allclose(pinhole, [640, 480])


@pytest.mark.parametrize("spec", [
    EpisodeSpec(EstimatorSpec("noisy", trans_sigma_mm=5.0, rot_sigma_deg=5.0), SingleObject(4), 1,
                loop=ClosedLoop("wrist")),
    EpisodeSpec(EstimatorSpec("noisy", trans_sigma_mm=5.0, rot_sigma_deg=5.0), Pile((4, 5, 10, 14, 21), (4, 5)), 2,
                depth_noise="kinect"),
], ids=["closed-loop-wrist", "pile"])
def test_recording_changes_no_record(tmp_path, spec):
    """Recording reads what the episode computed and draws nothing of its own."""
    without = _episode(spec)
    with_it = _episode(spec, (RecordChoice("all"), str(tmp_path)))
    assert {k: v for k, v in with_it.items() if k not in TIMES} == {k: v for k, v in without.items() if k not in TIMES}
    chunks = _chunks(recording_path(tmp_path, spec.key))
    if spec.scene.many_objects:
        assert "/world/obstacles" in chunks  # the collision scene its grasp was planned among
    else:
        assert "/world/wrist_camera" in chunks  # the closed loop's wrist frames


def test_recording_changes_no_record_of_a_closed_loop_t6d_episode(tmp_path):
    from t6d.shipped import shipped_paths

    checkpoint, _ = shipped_paths()
    t6d = EstimatorSpec("t6d", checkpoint=str(checkpoint), score_threshold=0.36)
    spec = EpisodeSpec(t6d, SingleObject(5), 0, loop=ClosedLoop())
    without = _episode(spec)
    with_it = _episode(spec, (RecordChoice("all"), str(tmp_path)))
    assert {k: v for k, v in with_it.items() if k not in TIMES} == {k: v for k, v in without.items() if k not in TIMES}


def test_only_chosen_episodes_keep_a_file_and_none_is_left_half_written(tmp_path):
    spec = EpisodeSpec(EstimatorSpec("oracle"), SingleObject(4), 0)
    record = _episode(spec, (RecordChoice("failures"), str(tmp_path)))
    assert record["success"] and not list(tmp_path.iterdir())


def test_show_re_runs_an_unrecorded_episode_and_checks_its_record(tmp_path, capsys):
    from bench_cli import bench_main

    code, _, err = bench_main(tmp_path, capsys, "--objects", "4", "--seeds", "1", "--estimator", "oracle")
    assert code == 0, err
    from cli.main import main

    key = "oracle|4|0|depth=kinect|rgb=d435"
    assert main(["bench", "show", str(tmp_path / "out"), key]) == 0
    out = capsys.readouterr().out
    assert "the record is the stored one" in out and recording_path(tmp_path / "out" / "recordings", key).is_file()
    assert main(["bench", "show", str(tmp_path / "out"), "oracle|99|0"]) == 2
    assert "is not an episode of" in capsys.readouterr().err


@pytest.mark.parametrize("args,message", [
    (("--record", "sometimes"), "'sometimes' is neither failures, all nor a key of this grid"),
    (("--record-dir", "x"), "--record-dir is where --record writes"),
])
def test_bad_record_values_answer_in_one_line(tmp_path, capsys, args, message):
    from bench_cli import bench_main

    code, _, err = bench_main(tmp_path, capsys, "--objects", "4", "--seeds", "1", "--estimator", "oracle", *args)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_a_missing_rerun_sdk_answers_in_one_line_with_the_install(tmp_path, capsys, monkeypatch):
    import builtins

    from bench_cli import bench_main

    real_import = builtins.__import__

    def no_rerun(name, *a, **k):
        if name == "rerun" or name.startswith("rerun."):
            raise ImportError("No module named 'rerun'")
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_rerun)
    code, _, err = bench_main(tmp_path, capsys, "--objects", "4", "--seeds", "1", "--estimator", "oracle",
                              "--record", "failures")
    assert code == 2 and 'pip install -e ".[viz]"' in err and len(err.strip().splitlines()) == 1
