"""Menagerie folders resolve in the documented order, and a miss says how to fix it."""

from __future__ import annotations

import pytest

from envs.errors import MenagerieNotFoundError
from envs.robots.menagerie import MENAGERIE_ENV_VAR, resolve_robot_folder


def _fake_root(tmp_path):
    (tmp_path / "robotiq_2f85").mkdir(parents=True)
    (tmp_path / "robotiq_2f85" / "2f85.xml").write_text("<mujoco/>")
    return tmp_path


def test_explicit_path_wins_over_the_environment(tmp_path, monkeypatch):
    root = _fake_root(tmp_path / "a")
    monkeypatch.setenv(MENAGERIE_ENV_VAR, str(tmp_path / "nowhere"))
    assert resolve_robot_folder("robotiq_2f85", root) == (root / "robotiq_2f85").resolve()
    assert resolve_robot_folder("robotiq_2f85", root / "robotiq_2f85") == (root / "robotiq_2f85").resolve()


def test_environment_variable_is_used_without_a_path(tmp_path, monkeypatch):
    root = _fake_root(tmp_path)
    monkeypatch.setenv(MENAGERIE_ENV_VAR, str(root))
    assert resolve_robot_folder("robotiq_2f85") == (root / "robotiq_2f85").resolve()


def test_missing_folder_raises_with_what_was_tried_and_the_fix(tmp_path, monkeypatch):
    monkeypatch.setenv(MENAGERIE_ENV_VAR, str(tmp_path))
    with pytest.raises(MenagerieNotFoundError) as e:
        resolve_robot_folder("robotiq_2f85", tmp_path / "x")
    msg = str(e.value)
    assert "explicit path" in msg and MENAGERIE_ENV_VAR in msg and "export" in msg


def test_shared_menagerie_copy_resolves_when_configured(menagerie):
    assert (resolve_robot_folder("robotiq_2f85") / "2f85.xml").is_file()
    assert (resolve_robot_folder("franka_emika_panda") / "panda.xml").is_file()
