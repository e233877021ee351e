"""``benchmark.results``: a results folder's records as a pandas table, every schema read."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmark.grid import EpisodeSpec, EstimatorSpec
from benchmark.record import FIELD_GROUP, OLD_SCHEMA_DEFAULTS, SCHEMA, RecordError
from benchmark.results import frame, load
from benchmark.runner import RECORDS
from benchmark.scenarios.pile import Pile
from benchmark.scenarios.single import SingleObject
from envs.attempt_result import PileFacts
from t6d.metrics import PoseErrors
from tests.bench_fakes import synthetic_record


def _record(spec, outcome, errors=None):
    pile = PileFacts(5, 0.6, 1, 0, 0) if spec.scene.name == "clutter" else None
    return synthetic_record(spec, outcome, errors, pile=pile).to_dict()


def test_a_folder_loads_as_one_row_per_episode_with_units_and_missing_values(tmp_path):
    noisy = EstimatorSpec("noisy", 10.0, 5.0)
    records = [_record(EpisodeSpec(EstimatorSpec("oracle"), SingleObject(4), s), "success",
                       PoseErrors(0.0, 0.0, 0.0, 0.0)) for s in range(2)]
    records += [_record(EpisodeSpec(noisy, SingleObject(4), 0), "slipped", PoseErrors(0.02, 0.01, 4.0, 0.012)),
                _record(EpisodeSpec(noisy, Pile((4, 5)), 1), "no_detection")]
    old = {k: v for k, v in records[0].items() if k not in OLD_SCHEMA_DEFAULTS[1] and k != "schema"}
    old["key"] += "#schema1"
    (tmp_path / RECORDS).write_text("".join(json.dumps(r) + "\n" for r in records + [old]))

    df = load(tmp_path)
    assert len(df) == 5 and list(df.columns) == list(FIELD_GROUP) + ["schema"]
    assert df.attrs["units"]["trans_err_mm"] == "mm" and df.attrs["units"]["wall_time"] == "s"
    assert df["schema"].tolist() == [SCHEMA] * 5  # the old line read as the current schema
    assert df.loc[4, "depth_noise"] == "off" and df.loc[4, "robot"] == "2f85"  # schema 1's declared defaults
    assert df.loc[2, "trans_err_mm"] == pytest.approx(12.0) and np.isnan(df.loc[3, "add_s"])
    assert df.loc[3, "scene"] == "clutter" and df.loc[3, "target_visib_fract"] == pytest.approx(0.6)
    assert df.loc[0, "n_objects"] is None or np.isnan(df.loc[0, "n_objects"])  # not a pile
    rates = df.groupby("estimator")["success"].mean()
    assert rates["oracle"] == 1.0 and rates["noise t10mm r5deg"] == 0.0


def test_an_empty_folder_is_an_empty_table_and_a_bad_record_an_error(tmp_path):
    assert len(load(tmp_path)) == 0 and "success" in load(tmp_path).columns
    with pytest.raises(RecordError, match=r"unknown fields \[.bogus.\]"):
        frame([{**_record(EpisodeSpec(EstimatorSpec("oracle"), SingleObject(4), 0), "success"), "bogus": 1}])
