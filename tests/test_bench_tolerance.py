"""The tolerance study's preset grid (#13 part 2): its seeds, its rounds, early stopping, resuming."""

import json

from benchmark.stats import wilson_interval
from benchmark.tolerance_study import (STUDY_FAMILIES, STUDY_LEVELS, family_levels, n_rounds, planned_episodes,
                                  round_estimators, study_seed_count)


def _rec(obj_id, family, level, success, seed=0):
    kind = "oracle" if family == "" else "noisy"
    return {"obj_id": obj_id, "kind": kind, "noise_family": family, "noise_level": level, "success": success,
            "seed": seed}


def test_the_preset_has_enough_seeds_for_plus_minus_15_points_at_90_percent():
    n = study_seed_count()
    lo, hi = wilson_interval(0.9 * n, n)
    assert hi - lo <= 0.30
    lo1, hi1 = wilson_interval(0.9 * (n - 1), n - 1)
    assert hi1 - lo1 > 0.30  # and no fewer would do
    assert n == 17


def test_round_zero_is_the_oracle_then_every_level_for_the_objects_it_lifted():
    r0 = round_estimators([], [4, 5], 0)
    assert {o: [s.kind for s in v] for o, v in r0.items()} == {4: ["oracle"], 5: ["oracle"]}
    records = [_rec(4, "", 0.0, False), _rec(4, "", 0.0, True, seed=1), _rec(5, "", 0.0, False),
               _rec(5, "", 0.0, False, seed=1)]
    r1 = round_estimators(records, [4, 5], 1)
    assert 5 not in r1  # the oracle never lifted object 5: no tolerance to measure
    assert [(s.family, s.level) for s in r1[4]] == [(f, lv) for f in STUDY_FAMILIES for lv in family_levels(f)]
    assert {s.level for s in r1[4]} == set(STUDY_LEVELS["mm"]) | set(STUDY_LEVELS["deg"])
    assert n_rounds() == 2
    assert planned_episodes(21, 17) == 21 * 17 * (1 + 5 * len(STUDY_FAMILIES))


def test_the_study_runs_resumes_and_reports(tmp_path, capsys):
    """Two stand-in objects, one seed, through the CLI: the master chef can (wider than the
    stroke: the oracle fails, no family runs) and the soup can; a rerun adds nothing."""
    from cli.main import main

    out = tmp_path / "study"
    args = ["bench", "--study", "tolerance", "--objects", "1,4", "--seeds", "1", "--workers", "1", "--out", str(out),
            "--no-progress"]
    out.mkdir()
    from envs.robots.gripper import resolve_gripper

    other = {"key": "oracle|4|99", "estimator": "oracle", "kind": "oracle", "obj_id": 4, "seed": 99, "success": True,
             "robot": "2f85", "gripper": resolve_gripper("auto").label}
    (out / "records.jsonl").write_text(json.dumps(other) + "\n")  # another run's record in the folder
    assert main(args) == 0
    lines = (out / "records.jsonl").read_text().splitlines()[1:]
    records = [json.loads(line) for line in lines]
    summary = json.loads((out / "summary.json").read_text())["estimators"]
    assert summary["oracle"]["episodes"] == 2  # the study's report: its own episodes only
    by_object = {o: [r for r in records if r["obj_id"] == o] for o in (1, 4)}
    assert [r["kind"] for r in by_object[1]] == ["oracle"] and not by_object[1][0]["success"]
    assert by_object[4][0]["kind"] == "oracle" and by_object[4][0]["success"]
    assert {r["noise_family"] for r in by_object[4][1:]} == set(STUDY_FAMILIES)
    assert len({r["key"] for r in records}) == len(records)
    assert main(args) == 0
    assert (out / "records.jsonl").read_text().splitlines()[1:] == lines
    assert (out / "report.md").is_file() and (out / "summary.json").is_file()
