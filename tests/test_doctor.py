"""``t6d doctor``: each line that is wrong says how to fix it (a bad ``MUJOCO_GL``, missing data
roots), and a working install renders its test frame. In-process through ``cli.main.main``; the
test frame itself is rendered in a child process, as the command does."""

from __future__ import annotations

import os

import pytest

from cli.main import main


def doctor(capsys, *argv: str) -> tuple[int, list[str]]:
    code = main(["doctor", *argv])
    return code, capsys.readouterr().out.splitlines()


def line_and_fix(lines: list[str], name: str) -> tuple[str, str]:
    i = next(k for k, line in enumerate(lines) if line[2:].startswith(name))
    fix = lines[i + 1].strip() if i + 1 < len(lines) and lines[i + 1].strip().startswith("fix:") else ""
    return lines[i], fix


def test_a_bad_mujoco_gl_is_broken_and_says_how_to_fix_it(capsys, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "no-such-backend")
    code, lines = doctor(capsys)
    line, fix = line_and_fix(lines, "rendering")
    assert code == 1 and line.startswith("! ") and "MUJOCO_GL=no-such-backend: no test frame" in line
    assert fix.startswith("fix: export MUJOCO_GL=egl") and "libegl1" in fix


def test_the_default_backend_renders_a_timed_test_frame(capsys, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    _, lines = doctor(capsys)
    line, fix = line_and_fix(lines, "rendering")
    assert line.startswith("  ") and "MUJOCO_GL=egl: a 640x480 test frame in" in line and not fix
    for name in ("python", "torch", "device", "mujoco", "gymnasium", "checkpoint", "cache"):
        assert line_and_fix(lines, name)[0].startswith("  "), name
    assert "build" in line_and_fix(lines, "torch")[0]
    assert "t6d_direct_bench5" in line_and_fix(lines, "checkpoint")[0]


def test_missing_data_roots_name_the_stand_ins_and_the_variables_to_set(capsys, monkeypatch):
    monkeypatch.delenv("T6D_MODELS_DIR", raising=False)
    monkeypatch.setenv("MENAGERIE_ROOT", os.devnull)  # set, and holds no robot
    code, lines = doctor(capsys, "--no-render")
    assert code == 0  # stand-ins and the built-in gripper work
    line, fix = line_and_fix(lines, "object meshes")
    assert line.startswith("~ ") and "stand-ins" in line and fix.startswith("fix: export T6D_MODELS_DIR=")
    line, fix = line_and_fix(lines, "gripper")
    assert line.startswith("~ ") and "built-in" in line and fix.startswith("fix: export MENAGERIE_ROOT=")
    line, fix = line_and_fix(lines, "panda")
    assert line.startswith("~ ") and "--robot panda and --gripper franka_hand unavailable" in line and fix == "fix: as above"


def test_an_unreadable_models_folder_is_broken(capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("T6D_MODELS_DIR", str(tmp_path / "nowhere"))
    code, lines = doctor(capsys, "--no-render")
    line, fix = line_and_fix(lines, "object meshes")
    assert code == 1 and line.startswith("! ") and "does not exist" in line and "T6D_MODELS_DIR" in fix


def test_the_data_roots_found_are_named(capsys):
    if not (os.environ.get("T6D_MODELS_DIR") and os.environ.get("MENAGERIE_ROOT")):
        pytest.skip("T6D_MODELS_DIR and MENAGERIE_ROOT unset")
    code, lines = doctor(capsys, "--no-render")
    assert code == 0
    assert "objects from" in line_and_fix(lines, "object meshes")[0]
    assert "Menagerie robotiq_2f85 at" in line_and_fix(lines, "gripper")[0]
    assert "Menagerie franka_emika_panda at" in line_and_fix(lines, "panda")[0]
