"""The house plan, enforced: the import-linter contracts of ``pyproject.toml`` (layers sim ->
t6d -> envs -> benchmark -> cli, no import cycles inside a package) and ruff's rule set, run on
the working tree as CI runs them."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tool(name: str) -> str:
    path = shutil.which(name) or str(Path(sys.executable).parent / name)
    if not Path(path).exists():
        pytest.fail(f"{name} is not installed: it is part of the test extra (pip install -e '.[test]')")
    return path


def test_the_import_contracts_are_kept():
    proc = subprocess.run([_tool("lint-imports"), "--no-cache"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "0 broken" in proc.stdout


def test_ruff_finds_nothing():
    proc = subprocess.run([_tool("ruff"), "check", "--no-cache", "."], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]


def test_a_forbidden_import_breaks_a_contract(tmp_path):
    """The contracts can fail: a copy of the layout where sim imports envs is refused."""
    for package in ("sim", "t6d", "envs", "benchmark", "cli"):
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__", "*.safetensors"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    with open(tmp_path / "sim" / "units.py", "a") as f:
        f.write("\nimport envs.world  # noqa: E402,F401\n")
    proc = subprocess.run([_tool("lint-imports"), "--no-cache"], cwd=tmp_path, capture_output=True, text=True,
                          env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})
    assert proc.returncode != 0 and "BROKEN" in proc.stdout, proc.stdout[-3000:]
