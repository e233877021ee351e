"""The estimator-name grammar, parsed in one place (t6d.estimators.names): every spelling the
command line, the factory and the benchmark's grid accept, and the one unknown-name message."""

import pytest

from benchmark.grid import BUILTIN_KINDS, EstimatorSpec, estimator_specs
from t6d.estimators import EstimatorName, check_known, parse_estimator_name


@pytest.mark.parametrize("text, parsed", [
    ("oracle", EstimatorName("oracle")),
    ("t6d+depth", EstimatorName("t6d", "", "depth")),
    ("noisy+depth_box", EstimatorName("noisy", "", "depth_box")),
    ("bop:runs/x/results.csv+depth", EstimatorName("bop", "runs/x/results.csv", "depth")),
    ("remote:tcp://127.0.0.1:5577?timeout=2", EstimatorName("remote", "tcp://127.0.0.1:5577?timeout=2")),
    ("my_lab.adapter:make+depth_box", EstimatorName("plugin", "my_lab.adapter:make", "depth_box")),
    ("+depth", EstimatorName("plugin", "+depth")),  # a suffix alone is no refined estimator
])
def test_names_parse_and_print_back(text, parsed):
    assert parse_estimator_name(text) == parsed
    assert str(parsed) == text


def test_an_unknown_name_gets_the_one_message_naming_the_choices():
    for name in ("psychic", "psychic+depth", "structured"):
        with pytest.raises(ValueError, match="unknown estimator") as info:
            check_known(parse_estimator_name(name), builtin=BUILTIN_KINDS)
        assert "oracle, noisy, t6d" in str(info.value) and "bop:results.csv" in str(info.value)
    assert check_known(parse_estimator_name("structured")).kind == "structured"  # the factory knows it


def test_the_grid_builds_its_specs_from_the_same_parse():
    specs = estimator_specs(((10.0, 0.0),), names=("oracle", "noisy+depth", "bop:r.csv", "pkg.mod:make"))
    assert [s.name for s in specs] == ["oracle", "noisy+depth", "bop:r.csv", "pkg.mod:make"]
    assert specs[2] == EstimatorSpec("bop", source="r.csv")
    with pytest.raises(ValueError, match="unknown estimator"):
        estimator_specs((), names=("psychic",))
