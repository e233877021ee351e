"""Plug-in estimators by import path and entry point (#12 part 1)."""

import json
import sys

import pytest

from t6d.errors import EstimatorPluginError
from t6d.estimators import make_estimator, parse_estimator_args
from t6d.estimators.plugins import load_plugin, registered_estimators

PLUGIN = '''
from t6d.estimators import NoisyOracleEstimator, OracleEstimator

class Named(OracleEstimator):
    name = "my_oracle"

def make(scale=1.0, tag="x"):
    est = Named()
    est.scale, est.tag = scale, tag
    return est

def make_noisy(t_mm=0.0):
    return NoisyOracleEstimator(translation_sigma_mm=t_mm)

def boom():
    raise RuntimeError("no GPU here")

def not_an_estimator():
    return 42

VALUE = 3
'''


@pytest.fixture
def plugin_dir(tmp_path, monkeypatch):
    (tmp_path / "my_t6d_plugin.py").write_text(PLUGIN)
    (tmp_path / "broken_t6d_plugin.py").write_text("import does_not_exist_anywhere\n")
    dist = tmp_path / "my_t6d_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-t6d-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[t6d_grasp.estimators]\nlab_oracle = my_t6d_plugin:make\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    for name in ("my_t6d_plugin", "broken_t6d_plugin"):
        sys.modules.pop(name, None)


def test_a_plugin_is_built_by_import_path_with_its_arguments(plugin_dir):
    est = make_estimator("my_t6d_plugin:make", library=None, **parse_estimator_args(["scale=2.5", "tag=abc"]))
    assert est.name == "my_oracle" and est.scale == 2.5 and est.tag == "abc"


def test_a_registered_entry_point_is_a_name(plugin_dir):
    assert "lab_oracle" in registered_estimators()
    assert make_estimator("lab_oracle").name == "my_oracle"


@pytest.mark.parametrize("spec, words", [
    ("broken_t6d_plugin:make", "does not import"),
    ("my_t6d_plugin:nothing_here", "has no attribute 'nothing_here'"),
    ("my_t6d_plugin:boom", "raised RuntimeError: no GPU here"),
    ("my_t6d_plugin:not_an_estimator", "returned a int, expected a t6d.estimators.Estimator"),
    ("my_t6d_plugin:VALUE", "not a callable"),
])
def test_a_bad_plugin_is_one_clear_line(plugin_dir, spec, words):
    with pytest.raises(EstimatorPluginError, match=words) as info:
        load_plugin(spec)
    assert "\n" not in str(info.value)


def test_estimator_arguments_are_literals_or_strings():
    assert parse_estimator_args(["a=1", "b=0.5", "c=True", "d=hello", "e=[1, 2]"]) == \
        {"a": 1, "b": 0.5, "c": True, "d": "hello", "e": [1, 2]}
    with pytest.raises(ValueError, match="key=value"):
        parse_estimator_args(["novalue"])


def test_list_estimators_prints_builtin_and_registered(plugin_dir, capsys):
    from cli.main import main

    assert main(["bench", "--list-estimators"]) == 0
    out = capsys.readouterr().out
    assert "oracle" in out and "t6d" in out and "lab_oracle (my_t6d_plugin:make)" in out


def test_bench_with_a_bad_plugin_exits_2_in_one_line(plugin_dir, tmp_path, capsys):
    from cli.main import main

    assert main(["bench", "--estimator", "my_t6d_plugin:boom", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("t6d bench:") and "no GPU here" in err and "\n" not in err


def test_bench_runs_a_plugin_and_labels_it_by_its_name(plugin_dir, tmp_path, capsys):
    from benchmark.worker import available_objects
    from cli.main import main

    obj = available_objects()[0]
    out = tmp_path / "bench"
    args = ["bench", "--objects", str(obj), "--seeds", "1", "--workers", "1", "--no-progress", "--depth-noise", "off",
            "--out", str(out)]
    # every plug-in gets the same --estimator-arg: make_noisy takes no 'scale', a one-line error
    assert main(args + ["--estimator", "my_t6d_plugin:make,my_t6d_plugin:make_noisy", "--estimator-arg", "scale=2"]) == 2
    err = capsys.readouterr().err
    assert "make_noisy" in err and "scale" in err
    assert main(args + ["--estimator", "my_t6d_plugin:make", "--estimator-arg", "scale=2"]) == 0
    records = [json.loads(line) for line in (out / "records.jsonl").read_text().splitlines()]
    labels = {r["estimator"]: r for r in records}
    assert set(labels) == {"oracle", "my_oracle[scale=2]"}
    assert labels["my_oracle[scale=2]"]["outcome"] == labels["oracle"]["outcome"]
    assert labels["my_oracle[scale=2]"]["source"] == "my_t6d_plugin:make"
    assert "my_oracle[scale=2]" in (out / "report.md").read_text()
