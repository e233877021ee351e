"""The pose-to-task benchmark: grid, streaming records, resume, workers, report; and one real
grasp episode on a stand-in (the Ray backend: tests/test_ray_backend.py)."""

import json

import numpy as np
import pytest

from benchmark.grid import TIMING_FIELDS, EstimatorSpec, build_grid, estimator_specs
from benchmark.report import success_by_error, summarise, write_report
from benchmark.stats import clustered_median_ci, wilson_interval
from benchmark.runner import RECORDS, read_records, run_grid
from benchmark.scenarios.single import SingleObject

from bench_fakes import fake_episode


def grid(seeds=3):
    return build_grid(estimator_specs(((10.0, 0.0), (30.0, 5.0))), [1, 2], list(range(seeds)))


def strip(records):
    return sorted(({k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in records), key=lambda r: r["key"])


def test_grid_covers_estimators_objects_and_seeds_once():
    specs = grid()
    assert len(specs) == 3 * 2 * 3 and len({s.key for s in specs}) == len(specs)
    assert {s.estimator.label for s in specs} == {"oracle", "noise t10mm r0deg", "noise t30mm r5deg"}
    with pytest.raises(ValueError, match="needs a checkpoint"):
        EstimatorSpec("t6d")


def test_records_stream_and_a_rerun_resumes_without_duplicates(tmp_path):
    specs = grid()
    first = run_grid(specs[:7], tmp_path, fake_episode, progress=False)
    assert len(first) == 7
    # A kill mid-write leaves a partial line: it is dropped and that episode redone.
    with open(tmp_path / RECORDS, "a") as f:
        f.write('{"key": "oracle|2|2", "estim')
    all_records = run_grid(specs, tmp_path, fake_episode, progress=False)
    assert len(all_records) == len(specs)
    lines = (tmp_path / RECORDS).read_text().splitlines()
    assert len(lines) == len(specs) and all(json.loads(line) for line in lines)
    assert run_grid(specs, tmp_path, fake_episode, progress=False) and len(read_records(tmp_path)) == len(specs)


def test_records_are_the_same_whatever_the_worker_count(tmp_path):
    specs = grid(seeds=2)
    one = run_grid(specs, tmp_path / "one", fake_episode, workers=1, progress=False)
    two = run_grid(specs, tmp_path / "two", fake_episode, workers=2, progress=False)
    assert strip(one) == strip(two)


def test_the_median_interval_resamples_whole_seeds():
    # Each seed's five objects share one viewpoint draw: here their errors are equal within a seed, so the
    # data hold 20 independent values, not 100. Resampling seeds gives the interval of the median of
    # 20 draws from 0..19 mm; resampling the 100 episodes alone would give one about half as wide.
    by_seed = [[float(s)] * 5 for s in range(20)]
    lo, hi = clustered_median_ci(by_seed)
    assert lo <= 9.5 <= hi and lo <= 6.5 and hi >= 12.5
    episodes = clustered_median_ci([[v] for g in by_seed for v in g])
    assert (hi - lo) > 1.5 * (episodes[1] - episodes[0])
    assert clustered_median_ci(by_seed) == (lo, hi)  # deterministic
    assert clustered_median_ci([[4.0, 4.0], [4.0]]) == (4.0, 4.0)
    assert clustered_median_ci([[], []]) is None and clustered_median_ci([]) is None


def test_the_reported_median_interval_does_not_depend_on_the_records_order():
    # Workers finish in any order, and records.jsonl holds them so: the report resamples the seeds
    # in seed order, so the same records give the same interval.
    errors = np.random.default_rng(5).normal(0.0, 30.0, size=(20, 2))  # [mm] per seed and object
    records = [{"estimator": "e", "obj_id": o, "object": f"obj{o}", "seed": seed, "success": True, "adds": 0.01,
                "add_s": 0.01, "outcome": "success", "wall_time": 1.0, "trans_ray_mm": float(errors[seed, o - 1])}
               for seed in range(20) for o in (1, 2)]
    shuffled = [records[i] for i in np.random.default_rng(3).permutation(len(records))]
    interval = summarise(records)["e"]["median_ray_ci95"]
    assert interval is not None and summarise(shuffled)["e"]["median_ray_ci95"] == interval


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_summary_report_and_plots(tmp_path):
    records = run_grid(grid(), tmp_path, fake_episode, progress=False)
    summary = write_report(records, tmp_path)
    assert set(summary) == {"oracle", "noise t10mm r0deg", "noise t30mm r5deg"}
    oracle = summary["oracle"]
    assert oracle["episodes"] == 6 and oracle["success_rate"] == sum(
        r["success"] for r in records if r["estimator"] == "oracle") / 6
    assert oracle["per_object"]["obj1"]["episodes"] == 3
    assert summary["noise t30mm r5deg"]["success_rate"] <= oracle["success_rate"]
    report = (tmp_path / "report.md").read_text()
    assert "## Grasp success per object" in report and "| obj2 |" in report and "AUC of ADD-S" in report
    for png in ("pose_to_task.png", "accuracy_threshold.png", "outcomes.png"):
        assert (tmp_path / png).stat().st_size > 1000
    bins = success_by_error(records)
    assert sum(b["n"] for b in bins) == len(records)


def test_plots_survive_bins_that_all_fail_or_all_succeed(tmp_path):
    records = run_grid(grid(seeds=1), tmp_path, fake_episode, progress=False)
    for k, r in enumerate(records):
        r["success"] = k % 2 == 0  # many one-sided bins
        r["add_s"] = 0.001 * (k % 3)
    for r in records[:20]:
        r["success"] = False
    write_report(records, tmp_path)
    assert (tmp_path / "pose_to_task.png").is_file()


def test_missing_poses_count_as_failures_in_the_auc(tmp_path):
    records = run_grid(grid(seeds=1), tmp_path, fake_episode, progress=False)
    for r in records:
        r["add"] = r["adds"] = r["add_s"] = None
        r["outcome"], r["success"] = "no_detection", False
    s = summarise(records)
    assert all(v["auc_adds"] == 0.0 and v["outcomes"] == {"no_detection": 2} for v in s.values())


def test_the_summary_and_report_give_median_pose_errors_over_the_episodes_with_a_pose(tmp_path):
    from benchmark.report import terminal_table

    records = run_grid(grid(seeds=3), tmp_path, fake_episode, progress=False)
    oracle = {(r["obj_id"], r["seed"]): r for r in records if r["estimator"] == "oracle"}
    errors = {(1, 0): (-30.0, 4.0, 10.0), (1, 1): (10.0, 2.0, 170.0), (1, 2): (20.0, 8.0, 40.0),
              (2, 0): (5.0, 1.0, 1.0), (2, 1): (-6.0, 3.0, 2.0), (2, 2): (7.0, 5.0, 3.0)}
    for key, (ray, lateral, rot) in errors.items():
        oracle[key].update(trans_ray_mm=ray, trans_lateral_mm=lateral, rot_err_deg=rot)
    oracle[1, 2].update(add=None, adds=None, add_s=None, trans_ray_mm=None, trans_lateral_mm=None, rot_err_deg=None,
                        outcome="no_detection", success=False)  # obj1 seed 2 gave no pose
    summary = write_report(records, tmp_path)
    errors = summary["oracle"]["pose_errors"]
    # |along the ray| of the five with a pose: 30, 10, 5, 6, 7 -> 7; across: 4, 2, 1, 3, 5 -> 3; rotation 1..170 -> 3
    assert errors == {"with_pose": 5, "median_ray_mm": 7.0, "median_lateral_mm": 3.0, "median_rot_err_deg": 3.0}
    assert summary["oracle"]["per_object"]["obj1"]["pose_errors"] == {
        "with_pose": 2, "median_ray_mm": 20.0, "median_lateral_mm": 3.0, "median_rot_err_deg": 90.0}
    # the fake's noisy estimators record no split of the translation error: no median, not 0
    assert summary["noise t10mm r0deg"]["pose_errors"]["median_ray_mm"] is None
    report = (tmp_path / "report.md").read_text()
    assert "## Median pose errors per object" in report and "| obj1 | 20 / 3 mm, 90 deg |" in report
    # the overall median along the ray carries its interval, the seeds resampled: seed 0's |30|, 5; seed 1's 10, 6;
    # seed 2's 7 (obj1 gave no pose there)
    lo, hi = summary["oracle"]["median_ray_ci95"]
    assert (lo, hi) == clustered_median_ci([[30.0, 5.0], [10.0, 6.0], [7.0]]) and lo <= 7.0 <= hi and lo < hi
    assert summary["noise t10mm r0deg"]["median_ray_ci95"] is None  # no split of the error recorded: no interval
    assert f"| **all** | **7 [{lo:.0f}, {hi:.0f}] / 3 mm, 3 deg** | **- / - mm, 0 deg** |" in report
    header, oracle_row = terminal_table(summary).splitlines()[1:3]
    assert header.split()[-4:] == ["ray", "mm", "rot", "deg"] and oracle_row.split()[-2:] == ["7", "3"]


@pytest.mark.slow
def test_t6d_bench_runs_real_grasps_and_writes_the_report(tmp_path, capsys):
    from cli.main import main

    out = tmp_path / "bench"
    assert main(["bench", "--out", str(out), "--objects", "4", "--seeds", "1", "--workers", "1",
                 "--noise", "40,0", "--no-progress"]) == 0
    records = read_records(out)
    assert [r["estimator"] for r in sorted(records, key=lambda r: r["key"])] == ["noise t40mm r0deg", "oracle"]
    oracle = next(r for r in records if r["kind"] == "oracle")
    assert oracle["outcome"] == "success" and oracle["add"] < 1e-6
    assert (out / "report.md").is_file() and "oracle" in capsys.readouterr().out


@pytest.mark.slow
def test_real_episodes_give_the_same_records_with_one_and_two_workers(tmp_path):
    from benchmark.worker import init_worker, run_episode

    specs = build_grid(estimator_specs(((20.0, 10.0),)), [4], [0])  # oracle + one noise level, one seed
    init_worker()
    one = run_grid(specs, tmp_path / "one", run_episode, workers=1, progress=False, initializer=init_worker)
    two = run_grid(specs, tmp_path / "two", run_episode, workers=2, progress=False, initializer=init_worker)
    assert strip(one) == strip(two) and len(one) == 2


def test_a_bench_folder_holds_one_robot(tmp_path):
    import json

    from benchmark.run import run_benchmark
    from envs.errors import EnvConfigError

    (tmp_path / "records.jsonl").write_text(json.dumps({"key": "oracle/4/0", "robot": "panda"}) + "\n")
    with pytest.raises(EnvConfigError, match="robot"):
        run_benchmark([], tmp_path, robot="2f85")


def test_t6d_score_threshold_is_part_of_the_estimator_and_its_key():
    from benchmark.grid import EpisodeSpec, estimator_specs

    default = estimator_specs((), checkpoint="m.safetensors")[-1]
    low = estimator_specs((), checkpoint="m.safetensors", score_threshold=0.0)[-1]
    assert default.label == "t6d" and low.label == "t6d score>=0" and low.score_threshold == 0.0
    assert EpisodeSpec(default, SingleObject(4), 0).key != EpisodeSpec(low, SingleObject(4), 0).key
    assert EpisodeSpec.from_dict(EpisodeSpec(low, SingleObject(4), 0).to_dict()) == EpisodeSpec(low, SingleObject(4), 0)


def test_a_bench_folder_holds_one_gripper(tmp_path):
    from benchmark.run import run_benchmark
    from envs.errors import EnvConfigError

    # A record without a gripper field was written with Menagerie's (before the built-in one).
    (tmp_path / "records.jsonl").write_text(json.dumps({"key": "oracle/4/0", "robot": "2f85"}) + "\n")
    with pytest.raises(EnvConfigError, match="gripper.*robotiq_2f85 \\(Menagerie\\)"):
        run_benchmark([], tmp_path, gripper="builtin")


def test_records_summary_and_report_name_the_gripper(tmp_path):
    from benchmark.report import terminal_table
    from benchmark.worker import init_worker, run_episode

    specs = build_grid(estimator_specs(()), [4], [0])  # the oracle on the soup can stand-in
    init_worker(gripper="builtin")
    try:
        records = run_grid(specs, tmp_path, run_episode, progress=False)
    finally:
        init_worker()
    assert records[0]["gripper"] == "builtin_parallel_jaw" and records[0]["robot"] == "2f85"
    assert records[0]["success"], records[0]["outcome"]
    summary = write_report(records, tmp_path)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert summary["oracle"]["gripper"] == saved["estimators"]["oracle"]["gripper"] == "builtin_parallel_jaw"
    assert "gripper: builtin_parallel_jaw" in (tmp_path / "report.md").read_text()
    assert "builtin_parallel_jaw" in terminal_table(summary)


def test_t6d_bench_robot_panda_without_menagerie_says_what_to_set_in_one_line(tmp_path, monkeypatch, capsys):
    import sys

    from cli.main import main

    monkeypatch.delenv("MENAGERIE_ROOT", raising=False)
    monkeypatch.setitem(sys.modules, "mujoco_menagerie", None)
    assert main(["bench", "--robot", "panda", "--out", str(tmp_path), "--objects", "4", "--seeds", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "MENAGERIE_ROOT" in err and "Traceback" not in err


def test_a_nan_estimator_finishes_the_run_and_the_report_counts_invalid_estimates(tmp_path, capsys):
    """Issue #14: ``t6d bench --estimator noisy --noise nan,0`` used to abort on scipy's "data must
    be finite"; now each such episode is an ``invalid_estimate`` scored as a miss, and a rerun resumes."""
    from cli.main import main

    out = tmp_path / "nan"
    argv = ["bench", "--out", str(out), "--objects", "4", "--seeds", "1", "--workers", "1", "--estimator", "noisy",
            "--noise", "nan,0", "--depth-noise", "off", "--no-progress"]
    assert main(argv) == 0
    records = read_records(out)
    broken = [r for r in records if r["kind"] == "noisy"]
    assert len(records) == 2 and len(broken) == 1
    assert broken[0]["outcome"] == "invalid_estimate" and broken[0]["add"] is None and not broken[0]["success"]
    assert broken[0]["trans_sigma_mm"] is None and "NaN" not in (out / RECORDS).read_text()  # strict JSON
    summary = json.loads((out / "summary.json").read_text())["estimators"]
    assert summary["noise tnanmm r0deg"]["outcomes"] == {"invalid_estimate": 1}
    assert summary["noise tnanmm r0deg"]["auc_adds"] == 0.0
    assert "invalid_estimate" in (out / "report.md").read_text()
    assert main(argv) == 0 and len(read_records(out)) == 2  # the rerun resumes: nothing to redo


@pytest.mark.slow
def test_an_ungraspable_object_is_warned_about_once_per_run_not_once_per_worker(tmp_path, monkeypatch, capfd, caplog):
    """The parent decides graspability before the workers start; two spawned workers, each
    with the object in its grid, stay silent about it (their warnings would reach this process's
    fd 2 through logging's last-resort handler; the parent's reach caplog)."""
    import logging

    from cli.main import main

    from envs import grasp_sets

    monkeypatch.delenv("T6D_MODELS_DIR", raising=False)
    monkeypatch.setenv("T6D_CACHE_DIR", str(tmp_path / "cache"))  # cold: no verdict cached yet
    # a run in a fresh process: this one's earlier tests may have reported the object already
    monkeypatch.setattr(grasp_sets, "_REPORTED_UNGRASPABLE", set())
    with caplog.at_level(logging.WARNING):
        assert main(["bench", "--out", str(tmp_path / "b"), "--objects", "16", "--estimator", "oracle",
                     "--seeds", "6", "--workers", "2", "--gripper-source", "builtin", "--no-progress"]) == 0
    err = capfd.readouterr().err + "\n".join(r.getMessage() for r in caplog.records)
    assert err.count("standin_036_wood_block: no antipodal grasp") == 1, err
    assert len(read_records(tmp_path / "b")) == 6
