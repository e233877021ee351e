"""One typed path from estimate to record (#12 part 4): PoseErrors, EpisodeRecord, estimator_error."""

import math

import numpy as np

from benchmark.grid import EpisodeSpec, EstimatorSpec
from benchmark.record import EpisodeRecord
from benchmark.scenarios.single import SingleObject
from envs.attempt_result import SceneFacts
from envs.outcome import OUTCOMES, Outcome
from sim.pose import Pose
from t6d.metrics import PoseErrors
from tests.bench_fakes import synthetic_record


def test_pose_errors_are_zero_at_ground_truth_and_fill_for_a_miss():
    pts = np.random.default_rng(0).normal(size=(50, 3)) * 0.05
    T = Pose(np.eye(3), np.array([0.0, 0.0, 0.8]))
    e = PoseErrors.between(T, T, pts)
    assert e.add == e.adds == e.rot_err_deg == e.trans_err == 0.0
    assert math.isinf(PoseErrors.miss().add) and PoseErrors.miss(float("nan")).as_info()["add"] != 0.0
    assert set(e.as_info()) == {"add", "adds", "rotation_error_deg", "translation_error", "translation_along_ray",
                                "translation_lateral", "pad_error", "rotation_axis_obj"}
    assert e.trans_ray == e.trans_lateral == 0.0 and e.as_info()["rotation_axis_obj"] is None
    assert math.isnan(e.pad_err)  # no pads given


def test_estimator_error_is_an_outcome():
    assert Outcome.ESTIMATOR_ERROR in OUTCOMES


def test_a_record_round_trips_through_its_dict():
    class Obj:
        obj_id, name, symmetric, diameter = 4, "can", False, 0.12

    spec = EpisodeSpec(EstimatorSpec("noisy", 10.0, 5.0), SingleObject(4), 3)
    r = synthetic_record(spec, "slipped", PoseErrors(0.02, 0.01, 3.0, 0.005), obj=Obj, detail="lost it")
    assert r.add_s == 0.02 and r.trans_err_mm == 5.0 and r.outcome == "slipped" and not r.success
    assert r.trans_ray_mm is None and r.pad_err_mm is None and r.rot_axis_obj is None  # not measured: None
    assert r.last_add_s == 0.02 and r.n_feasible_grasps == 12 and r.detail == "lost it"
    assert EpisodeRecord.from_dict(r.to_dict()) == r
    failed = EpisodeRecord.failed(spec, RuntimeError("server gone"), label="x", robot="2f85", gripper="g", obj=Obj(),
                                  estimate_time=0.0, wall_time=0.1, scene=SceneFacts(0, True, True))
    assert failed.outcome == "estimator_error" and failed.add is None and "server gone" in failed.detail


def test_an_episode_whose_estimator_raises_is_recorded_as_estimator_error(monkeypatch):
    from benchmark import worker as benchmark
    from t6d.estimators import Estimator

    class Broken(Estimator):
        def estimate(self, rgb, depth, K):
            raise ConnectionError("the estimator is gone")

    benchmark.init_worker()
    obj_id = benchmark.library().obj_ids[0]
    spec = EpisodeSpec(EstimatorSpec("oracle"), SingleObject(obj_id), 0)
    monkeypatch.setattr(benchmark, "_estimator", lambda s: Broken())
    record = benchmark.run_episode(spec)
    assert record["outcome"] == "estimator_error" and "the estimator is gone" in record["detail"]
    assert record["success"] is False and record["add"] is None


def test_a_record_is_a_tree_of_small_groups_flattened_with_its_schema():
    from dataclasses import fields

    from benchmark.record import FIELD_GROUP, GROUPS, SCHEMA, UNITS

    assert all(len(fields(cls)) <= 25 for cls in GROUPS.values())
    assert len(FIELD_GROUP) == sum(len(fields(cls)) for cls in GROUPS.values())  # each field in one group
    assert not set(GROUPS) & set(FIELD_GROUP)  # a group's attribute never hides a field
    assert UNITS["trans_err_mm"] == "mm" and UNITS["add"] == "m" and UNITS["sim_time"] == "s"

    class Obj:
        obj_id, name, symmetric, diameter = 4, "can", True, 0.1

    spec = EpisodeSpec(EstimatorSpec("oracle"), SingleObject(4), 0)
    r = synthetic_record(spec, "success", PoseErrors(0.0, 0.0, 0.0, 0.0), obj=Obj)
    line = r.to_dict()
    assert line["schema"] == SCHEMA and set(line) == set(FIELD_GROUP) | {"schema"}
    assert r.add_s == 0.0 and r.result.outcome == "success" and r.setting.n_objects is None
    assert (r.scene, r.loop, r.task) == ("single", "open", "pick")  # the fields, not their groups
    cleared = r.with_fields(objects_left=2, sequence_end="cleared")
    assert cleared.objects_left == 2 and cleared.clearing.sequence_end == "cleared" and r.objects_left is None


def test_reading_checks_every_field_and_an_old_schema_gets_its_declared_defaults():
    import pytest

    from benchmark.record import OLD_SCHEMA_DEFAULTS, SCHEMA, RecordError, read_record

    old = {"key": "oracle/4/0", "estimator": "oracle", "kind": "oracle", "trans_sigma_mm": None, "rot_sigma_deg": None,
           "obj_id": 4, "object": "can", "seed": 0, "symmetric": False, "add": 0.0, "adds": 0.0, "add_s": 0.0,
           "rot_err_deg": 0.0, "trans_err_mm": 0.0, "outcome": "success", "success": True, "wall_time": 1.0}
    r = read_record(old)  # written before the schema was declared: schema 1
    assert r["schema"] == SCHEMA and r["loop"] == "open" and r["scene"] == "single" and r["robot"] == "2f85"
    assert all(r[k] == v for k, v in OLD_SCHEMA_DEFAULTS[1].items())
    with pytest.raises(RecordError, match="unknown fields \\['trans_err_m'\\]"):
        read_record({**old, "trans_err_m": 0.0})  # a misspelt field is an error, not None
    with pytest.raises(RecordError, match="missing \\['key'\\]"):
        read_record({k: v for k, v in old.items() if k != "key"})
    with pytest.raises(RecordError, match="missing"):
        read_record({**old, "schema": SCHEMA})  # the current schema declares no defaults: every field
    with pytest.raises(RecordError, match="schema 99"):
        read_record({**old, "schema": 99})
