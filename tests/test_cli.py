"""The ``t6d`` command line."""

import subprocess
import sys

import pytest

from cli.main import main


def test_t6d_help_lists_the_verbs(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "usage: t6d" in out
    for verb in ("info", "generate", "train", "eval", "bench", "serve", "viz"):
        assert verb in out


def test_t6d_help_runs_as_a_program_without_importing_torch():
    code = ("import sys; from cli.main import build_parser; build_parser(); "
            "assert 'torch' not in sys.modules, 'torch imported by --help'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_t6d_info_builds_and_times_a_small_model(capsys):
    assert main(["info", "--backbone", "resnet18", "--num-classes", "3", "--height", "64", "--width", "96"]) == 0
    out = capsys.readouterr().out
    assert "parameters:" in out and "logits (1, 20, 4)" in out


def _bad_inputs(tmp_path):
    """The bad inputs of issue #14 that used to print a traceback or do the wrong thing."""
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    bad_json, unknown = tmp_path / "bad.json", tmp_path / "unknown.json"
    bad_json.write_text("{not json")
    unknown.write_text('{"no_such_field": 1}')
    read_only = "/sys/t6d_test_out"  # sysfs: mkdir fails even for root (EPERM)
    out = str(tmp_path / "out")
    bench = ["bench", "--objects", "4", "--estimator", "oracle", "--no-progress"]
    train = ["train", "--data", str(tmp_path / "no_data")]
    return [
        bench + ["--out", out, "--seeds", "-1"], bench + ["--out", out, "--seeds", "0"],
        bench + ["--out", out, "--seed-offset", "-5"], bench + ["--out", out, "--noise=-5,2"],
        bench + ["--out", out, "--noise", "5"], bench + ["--out", out, "--noise", "1,2,3"],
        bench + ["--out", out, "--noise", "nan,inf"], bench + ["--out", out, "--workers", "0"],
        bench + ["--out", out, "--workers", "-3"],
        ["generate", "--out", out, "--workers", "0"], ["generate", "--out", out, "--workers", "-3"],
        bench + ["--out", str(a_file)], bench + ["--out", read_only], bench + ["--out", str(a_file / "sub")],
        ["generate", "--out", str(a_file)], ["generate", "--out", read_only],
        train + ["--out", str(a_file)], train + ["--out", read_only],
        train + ["--out", out, "--config", str(bad_json)], train + ["--out", out, "--config", str(unknown)],
        train + ["--out", out, "--config", str(tmp_path / "missing.json")],
        ["info", "--height", "-5"], ["info", "--width", "0"],
    ]


def test_every_bad_input_gets_one_line_on_stderr_and_a_non_zero_exit(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("T6D_MODELS_DIR", raising=False)  # stand-ins: nothing heavy is loaded
    monkeypatch.setenv("MENAGERIE_ROOT", "/nonexistent")  # no fallback warning either way
    for argv in _bad_inputs(tmp_path):
        try:
            code = main(argv)
        except SystemExit as e:
            code = e.code
        err = capsys.readouterr().err.strip()
        assert code not in (0, None), argv
        assert len(err.splitlines()) == 1 and "Traceback" not in err, (argv, err)
        assert err.startswith(f"t6d {argv[0]}"), (argv, err)


def test_an_os_error_on_a_path_the_user_did_not_give_is_not_hidden(tmp_path, monkeypatch):
    """The one-line handler is for the user's paths; the project's own bugs keep their traceback."""
    from cli import info as cli_info

    def broken(args):
        open("/nonexistent/t6d/internal/file")

    monkeypatch.setattr(cli_info, "run", broken)
    with pytest.raises(FileNotFoundError):
        main(["info", "--height", "8"])


def test_bad_inputs_fail_the_same_way_as_a_program(tmp_path):
    """One of them through the real entry point: exit status and stderr as a user sees them."""
    proc = subprocess.run([sys.executable, "-m", "cli.main", "bench", "--seeds", "-1", "--out", str(tmp_path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "--seeds" in proc.stderr


def test_robot_and_gripper_are_separate_choices_and_the_old_spellings_still_work_with_a_notice(capsys):
    from cli.main import build_parser

    parse = build_parser().parse_args
    args = parse(["bench"])
    assert args.robot == "2f85" and args.gripper == ("2f85", None) and args.gripper_source is None
    assert capsys.readouterr().err == ""  # the defaults say nothing
    args = parse(["bench", "--robot", "panda", "--gripper", "2f85", "--gripper-source", "builtin"])
    assert (args.robot, args.gripper, args.gripper_source) == ("panda", ("2f85", None), "builtin")
    assert capsys.readouterr().err == ""
    args = parse(["bench", "--robot", "2f85", "--gripper", "builtin"])
    assert args.robot == "2f85" and args.gripper == ("2f85", "builtin")
    err = capsys.readouterr().err.splitlines()
    assert err == ["t6d: --robot 2f85 is deprecated; say --robot floating (the same free-floating 2F-85)",
                   "t6d: --gripper builtin is deprecated; say --gripper-source builtin (--gripper names the model: "
                   "2f85, franka_hand)"]


def test_a_gripper_source_given_twice_in_two_ways_that_disagree_is_one_line(capsys, tmp_path):
    assert main(["bench", "--gripper", "builtin", "--gripper-source", "menagerie", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == ("t6d bench: --gripper builtin and --gripper-source menagerie disagree: give --gripper-source "
                       "alone")
    with pytest.raises(SystemExit) as e:
        main(["bench", "--robot", "humanoid"])
    assert e.value.code == 2 and "expected one of floating, panda, found 'humanoid'" in capsys.readouterr().err
