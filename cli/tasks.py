"""``t6d bench tasks DIR [DIR ...] [--out D]``: success across tasks on the same episodes from finished
``t6d bench`` folders (``benchmark.task_sweep``), no episode run: per task and estimator the success,
each task's drops between neighbouring estimators (a noise sweep's levels), and every task's drops
against the pick's, their difference and ratio with intervals; ``tasks.md`` and three CSVs in
``--out`` (default: ``tasks/`` in the first folder). A verb of ``t6d bench`` (``cli.bench``'s
``action``), its folders given before the options, as the leaderboard's.
"""

from __future__ import annotations

import argparse


def run(args: argparse.Namespace) -> int:
    """Write the comparison of ``args.folders`` into ``args.out`` (None: the first folder's ``tasks/``);
    a bad input is one line on stderr and exit status 2."""
    from benchmark.task_sweep import task_sweep, write_task_sweep
    from cli.leaderboard import from_folders

    done = from_folders(args, "tasks", task_sweep, write_task_sweep,
                        " (a pick folder and a place or insert folder of the same episodes)")
    if isinstance(done, int):
        return done
    sweep, paths = done
    rate = {(r["task"], r["estimator"]): r["success_rate"] for r in sweep.table.to_dict("records")}
    print(f"{'estimator':32s} " + " ".join(f"{t:>14s}" for t in sweep.tasks))
    for e in sweep.estimators:
        print(f"{e:32s} " + " ".join(f"{100 * rate[t, e]:13.1f}%" for t in sweep.tasks))
    print(f"{len(sweep.estimators)} estimators x {len(sweep.tasks)} tasks on {sweep.episodes} shared episodes; "
          "written: " + ", ".join(str(p) for p in paths))
    return 0
