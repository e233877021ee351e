"""``t6d bench tasks`` (``benchmark.task_sweep``, ``cli.tasks``): one episode across tasks, the drops and
their paired intervals, the ratio against the pick, the refusals, and the command line once."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmark.grid import EpisodeSpec, EstimatorSpec
from benchmark.runner import RECORDS
from benchmark.scenarios.single import SingleObject
from benchmark.stats import paired_difference
from benchmark.task_sweep import FILES, TaskSweepError, task_sweep
from t6d.metrics import PoseErrors
from tests.bench_fakes import synthetic_record

LOW, HIGH = EstimatorSpec("noisy", 2.0, 2.0), EstimatorSpec("noisy", 5.0, 5.0)
N = 40


def _record(estimator, seed: int, success: bool, task: str = "pick", clearance: float | None = None,
            robot: str = "2f85") -> dict:
    """A pick record of the synthetic kind, re-keyed as ``task`` records are (``|task=place``, an
    insertion's ``|clearance=10mm``) with the task's fields."""
    r = synthetic_record(EpisodeSpec(estimator, SingleObject(4), seed), "success" if success else "slipped",
                         PoseErrors(0.002, 0.001, 2.0, 0.002)).to_dict()
    if task != "pick":
        label, rest = r["key"].split("|", 1)
        obj, sd, *tail = rest.split("|")
        frag = f"task={task}" + (f"|clearance={clearance:g}mm" if clearance is not None else "")
        r["key"] = "|".join([label, obj, sd, frag, *tail])
    return {**r, "task": task, "insert_clearance_mm": clearance, "success": bool(success), "robot": robot}


def _folder(path, records):
    path.mkdir(parents=True, exist_ok=True)
    (path / RECORDS).write_text("".join(json.dumps(r) + "\n" for r in records))
    return str(path)



@pytest.fixture
def sweep_folders(tmp_path):
    """Pick loses 1 episode of 40 from LOW to HIGH, place 12 (on a different, seeded draw)."""
    pick_low = np.ones(N, dtype=bool)
    pick_high = pick_low.copy()
    pick_high[3] = False
    place_low = np.ones(N, dtype=bool)
    place_low[0] = False
    place_high = place_low.copy()
    place_high[[5, 8, 11, 14, 17, 20, 23, 26, 29, 32, 35, 38]] = False
    pick = _folder(tmp_path / "pick", [_record(LOW, s, ok) for s, ok in enumerate(pick_low)]
                   + [_record(HIGH, s, ok) for s, ok in enumerate(pick_high)])
    place = _folder(tmp_path / "place", [_record(LOW, s, ok, "place") for s, ok in enumerate(place_low)]
                    + [_record(HIGH, s, ok, "place") for s, ok in enumerate(place_high)])
    insert = _folder(tmp_path / "insert", [_record(e, s, True, "insert", 10.0) for e in (LOW, HIGH) for s in range(N)])
    return pick, place, insert, (pick_low, pick_high, place_low, place_high)


def test_one_episode_across_tasks_the_drops_and_the_ratio_against_the_pick(sweep_folders):
    pick, place, insert, (pick_low, pick_high, place_low, place_high) = sweep_folders
    s = task_sweep([pick, place, insert])
    assert s.tasks == ("pick", "place", "insert 10 mm") and s.estimators == (LOW.label, HIGH.label)
    assert s.episodes == N
    rate = s.table.set_index(["task", "estimator"])["success_rate"]
    assert rate["place", HIGH.label] == pytest.approx(place_high.mean()) and rate["insert 10 mm", LOW.label] == 1.0
    step = s.steps.set_index("task").loc["place"]
    d = paired_difference(place_low, place_high)
    assert step["drop"] == pytest.approx(12 / N) and [step["ci95_lo"], step["ci95_hi"]] == pytest.approx(d["ci95"])
    assert bool(s.steps["monotone_task"].all())
    r = s.ratios.set_index("task").loc["place"]
    assert r["reference_drop"] == pytest.approx(1 / N) and r["difference"] == pytest.approx(11 / N)
    assert r["ratio"] == pytest.approx(12.0)
    lo, hi = r["difference_ci95"]
    assert 0 < lo < 11 / N < hi
    assert r["ratio_ci95"] == (None, None)  # a resample without the pick's one failure: unbounded
    insert_row = s.ratios.set_index("task").loc["insert 10 mm"]
    assert insert_row["drop"] == 0 and insert_row["difference"] == pytest.approx(-1 / N)


def test_a_ratio_is_bounded_when_every_resample_keeps_the_picks_drop(tmp_path):
    # the pick loses 20 of 40, the place all 40: every resample's pick drop is positive
    pick = _folder(tmp_path / "pick", [_record(LOW, s, True) for s in range(N)]
                   + [_record(HIGH, s, s % 2 == 0) for s in range(N)])
    place = _folder(tmp_path / "place", [_record(LOW, s, True, "place") for s in range(N)]
                    + [_record(HIGH, s, False, "place") for s in range(N)])
    r = task_sweep([pick, place]).ratios.iloc[0]
    assert r["ratio"] == pytest.approx(2.0)
    lo, hi = r["ratio_ci95"]
    assert 1.0 < lo < 2.0 < hi


def test_a_rise_beyond_its_interval_is_not_monotone(tmp_path):
    pick = _folder(tmp_path / "pick", [_record(LOW, s, False) for s in range(N)] + [_record(HIGH, s, True)
                                                                                   for s in range(N)])
    place = _folder(tmp_path / "place", [_record(e, s, True, "place") for e in (LOW, HIGH) for s in range(N)])
    steps = task_sweep([pick, place]).steps.set_index("task")
    assert not steps.loc["pick", "monotone_task"] and steps.loc["place", "monotone_task"]


def test_folders_that_make_no_comparison_are_refused_in_one_line(tmp_path, sweep_folders):
    pick, place, insert, _ = sweep_folders
    with pytest.raises(TaskSweepError, match=r"one task only \(pick\)"):
        task_sweep([pick])
    with pytest.raises(TaskSweepError, match=r"no pick records .* \(tasks found: place, insert 10 mm\)"):
        task_sweep([place, insert])
    panda = _folder(tmp_path / "panda", [_record(e, s, True, "place", robot="panda") for e in (LOW, HIGH)
                                         for s in range(N)])
    with pytest.raises(TaskSweepError, match=r"differ in robot"):
        task_sweep([pick, panda])
    only_low = _folder(tmp_path / "low", [_record(LOW, s, True, "place") for s in range(N)])
    with pytest.raises(TaskSweepError, match=r"not every estimator ran every task"):
        task_sweep([pick, only_low])


def test_the_command_line_writes_the_files_or_answers_in_one_line(sweep_folders, tmp_path, capsys):
    from cli.main import main

    pick, place, insert, _ = sweep_folders
    out = tmp_path / "out"
    assert main(["bench", "tasks", pick, place, insert, "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(FILES)
    assert "| place |" in (out / "tasks.md").read_text()
    assert main(["bench", "tasks", pick]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("t6d bench tasks: one task only")
    assert main(["bench", "tasks"]) == 2 and "no folder given" in capsys.readouterr().err
