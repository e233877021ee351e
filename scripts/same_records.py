"""Run the fixed grids that tell whether a change kept every record (issue 50's acceptance): the
same commands on two trees, then ``scripts/compare_runs.py`` on their folders.

    python scripts/same_records.py --ref 4201d14 --out runs/records_before   # a git ref, as a worktree
    python scripts/same_records.py --tree . --out runs/records_after         # a working tree
    python scripts/compare_runs.py runs/records_before runs/records_after

Each grid is a ``t6d bench`` command run from the tree (``python -m cli.main``, the tree's own
packages first on the path, its ``tests/`` too for the plug-in estimators), with the data roots of
the environment (``T6D_MODELS_DIR``, ``MENAGERIE_ROOT``) unless the grid runs on the stand-ins.
Together they give every outcome label but ``unstable`` (which needs a diverging simulation:
``tests/test_envs_task.py`` makes one): ``success``, ``missed``, ``wrong_object``, ``slipped``,
``collision`` and ``no_detection`` in the real-mesh grids, ``invalid_estimate`` from the NaN noise
level, ``estimator_error`` from ``raising_estimator:make``. The latency is fixed (``--latency-ms``),
since a measured one differs from run to run. Grids that need the real meshes (and, for the Panda,
MuJoCo Menagerie) are skipped, with a line, when ``T6D_MODELS_DIR`` is unset; ``--only`` runs some of them.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REAL = "real"  # needs T6D_MODELS_DIR
STANDINS = "standins"  # the embedded stand-ins and the built-in gripper, whatever the environment says
FIVE = "4,5,10,14,21"  # the shipped checkpoint's objects

# name -> (data, t6d bench arguments after "bench")
GRIDS: dict[str, tuple[str, list[str]]] = {
    "defaults": (STANDINS, []),
    "single": (REAL, ["--objects", FIVE, "--estimator", "oracle,t6d,t6d+depth", "--seeds", "2"]),
    "bad_estimates": (STANDINS, ["--objects", "1,21", "--estimator", "noisy,raising_estimator:make", "--noise", "nan,0",
                                 "--seeds", "2"]),
    "clutter": (REAL, ["--scene", "clutter", "--objects", FIVE, "--estimator", "oracle,t6d", "--seeds", "4"]),
    "clear": (REAL, ["--scene", "clutter", "--task", "clear", "--objects", FIVE, "--estimator", "oracle",
                     "--clutter-objects", "3,4", "--seeds", "2"]),
    "closed": (REAL, ["--loop", "closed", "--camera", "wrist", "--motion", "slide:0.05", "--objects", "4,5",
                      "--estimator", "oracle,t6d", "--latency-ms", "60", "--seeds", "2"]),
    "tolerance": (REAL, ["--study", "tolerance", "--objects", "4", "--seeds", "2"]),
    "export": (REAL, ["export", "--objects", "4,5", "--seeds", "2"]),
    "ray": (STANDINS, ["--backend", "ray", "--objects", "1,4,21", "--seeds", "2"]),
    "panda": (REAL, ["--robot", "panda", "--objects", "4,5", "--estimator", "oracle,noisy", "--noise", "10,5", "--seeds", "2"]),
}


def run_grid(tree: Path, out: Path, name: str, log) -> float:
    data, argv = GRIDS[name]
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"),
               PYTHONPATH=os.pathsep.join([str(tree), str(tree / "tests"), os.environ.get("PYTHONPATH", "")]))
    if data == STANDINS:
        env.pop("T6D_MODELS_DIR", None)
        env.pop("MENAGERIE_ROOT", None)
    cmd = [sys.executable, "-m", "cli.main", "bench", *argv, "--out", str(out / name), "--workers", "2",
           "--no-progress"]
    start = time.perf_counter()
    done = subprocess.run(cmd, cwd=tree, env=env, stdout=log, stderr=subprocess.STDOUT)
    if done.returncode != 0:
        raise SystemExit(f"same_records: grid {name!r} failed (exit {done.returncode}); see {log.name}")
    return time.perf_counter() - start


def worktree(ref: str, where: Path) -> Path:
    repo = Path(__file__).resolve().parents[1]
    subprocess.run(["git", "-C", str(repo), "worktree", "add", "--detach", str(where), ref], check=True,
                   stdout=subprocess.DEVNULL)
    return where


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--tree", help="a working tree of this project")
    which.add_argument("--ref", help="a git ref of this repository, checked out as a temporary worktree")
    p.add_argument("--out", required=True, help="folder of the grids' output folders (one per grid)")
    p.add_argument("--only", help=f"comma-separated grids (default all: {', '.join(GRIDS)})")
    args = p.parse_args(argv)
    names = args.only.split(",") if args.only else list(GRIDS)
    unknown = [n for n in names if n not in GRIDS]
    if unknown:
        p.error(f"unknown grid {unknown[0]!r}; valid: {', '.join(GRIDS)}")
    out = Path(args.out).absolute()
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="same-records-") as tmp:
        tree = Path(args.tree).absolute() if args.tree else worktree(args.ref, Path(tmp) / "tree")
        try:
            # beside the folder, not in it: compare_runs compares every file the folder holds
            with open(out.with_name(out.name + ".log"), "a", encoding="utf-8") as log:
                for name in names:
                    if GRIDS[name][0] == REAL and not os.environ.get("T6D_MODELS_DIR"):
                        print(f"{name}: skipped (T6D_MODELS_DIR unset)")
                        continue
                    print(f"{name}: {run_grid(tree, out, name, log):.0f} s", flush=True)
        finally:
            if args.ref:
                subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=Path(__file__).parent,
                               check=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
