"""The shape issue 50 asks of envs/, benchmark/ and cli/, checked on every run: no module over ~500
lines (550), no dataclass over 25 fields, no function over 80 lines but the ones still to be cut (each capped at its length
today, so none grows and none joins them), and no test of an estimator's type (an estimator
declares what it needs: ``Estimator.reads_images``, ``plans_in_truth``, ``uses_ground_truth``)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("envs", "benchmark", "cli")
MAX_FIELDS, MAX_LINES, MAX_MODULE_LINES = 25, 80, 550
# (module, function) -> its length when this test was written: to be cut below MAX_LINES
STILL_LONG: dict[tuple[str, str], int] = {}


def modules():
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            yield path.relative_to(ROOT).as_posix(), ast.parse(path.read_text(encoding="utf-8"))


def is_dataclass(node: ast.ClassDef) -> bool:
    for d in node.decorator_list:
        target = d.func if isinstance(d, ast.Call) else d
        if (isinstance(target, ast.Name) and target.id == "dataclass") or (
                isinstance(target, ast.Attribute) and target.attr == "dataclass"):
            return True
    return False


def test_no_module_is_over_550_lines():
    big = {p: n for p in (p.relative_to(ROOT).as_posix() for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))
           if (n := len((ROOT / p).read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert not big, big


def test_no_dataclass_has_more_than_25_fields():
    big = [(path, n.name, sum(isinstance(b, ast.AnnAssign) for b in n.body))
           for path, tree in modules() for n in ast.walk(tree)
           if isinstance(n, ast.ClassDef) and is_dataclass(n) and sum(isinstance(b, ast.AnnAssign) for b in n.body) > MAX_FIELDS]
    assert not big, big


def test_no_function_grows_past_80_lines():
    long = {(path, n.name): n.end_lineno - n.lineno + 1 for path, tree in modules() for n in ast.walk(tree)
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > MAX_LINES}
    new = {k: v for k, v in long.items() if k not in STILL_LONG}
    grown = {k: (v, STILL_LONG[k]) for k, v in long.items() if k in STILL_LONG and v > STILL_LONG[k]}
    assert not new, f"functions over {MAX_LINES} lines: {new}"
    assert not grown, f"functions still to be cut that grew (now, then): {grown}"


def test_no_estimator_is_told_apart_by_its_type():
    pattern = re.compile(r"type\([^)]*\)\s+(?:is|in|not in)\b")
    found = [f"{p}:{i}" for pkg in (*PACKAGES, "t6d") for p in sorted((ROOT / pkg).rglob("*.py"))
             for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1) if pattern.search(line)]
    assert not found, found
