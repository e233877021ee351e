"""``t6d bench`` as a user runs it: a subprocess on the stand-ins (T6D_MODELS_DIR unset), the
built-in gripper, one worker, no progress bar."""

import os
import subprocess
import sys


def run_bench(tmp_path, *args, out="out", timeout=900) -> subprocess.CompletedProcess:
    """``t6d bench --out tmp_path/out ... args``; the completed process (text stdout, stderr)."""
    cmd = [sys.executable, "-m", "cli.main", "bench", "--out", str(tmp_path / out), "--gripper-source", "builtin",
           "--no-progress", "--workers", "1", *args]
    env = {k: v for k, v in os.environ.items() if k != "T6D_MODELS_DIR"}
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)


def bench_main(tmp_path, capsys, *args, out="out") -> tuple[int, str, str]:
    """The same command in this process (``cli.main.main``, as the ``t6d`` script calls it), for the
    checks that answer before any episode: (exit status, stdout, stderr). argparse's refusals exit
    with status 2, as the script does."""
    from cli.main import main

    argv = ["bench", "--out", str(tmp_path / out), "--gripper-source", "builtin", "--no-progress", "--workers", "1", *args]
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code
    captured = capsys.readouterr()
    return int(code or 0), captured.out, captured.err
