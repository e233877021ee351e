"""``t6d bench leaderboard DIR [DIR ...] [--out D]``: a leaderboard of grasp success from finished
``t6d bench`` folders (``benchmark.leaderboard``), no episode run.

Every estimator found in the folders, on the episodes all of them ran: success with its 95 %
interval, the AUCs and BOP's AR beside it, and every pair's paired success difference with an
exact McNemar test; ``leaderboard.md``, ``leaderboard.csv``, ``pairs.csv`` and ``leaderboard.png``
in ``--out`` (default: ``leaderboard/`` in the first folder). Estimators run in different runs on
the same grid compare as if run together; folders set up differently (robot, gripper, models,
scene, task, loop, sensor noise) are refused in one line naming the difference. A verb of
``t6d bench`` (``cli.bench``'s ``action``), so its folders are given before the options.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The folders of ``t6d bench leaderboard`` (a positional after ``cli.bench``'s ``action``)."""
    parser.add_argument("folders", nargs="*", metavar="DIR",
                        help="leaderboard: the t6d bench folders to rank (their records.jsonl), before the options")


def run(args: argparse.Namespace) -> int:
    """Write the leaderboard of ``args.folders`` into ``args.out`` (None: the first folder's
    ``leaderboard/``); a bad input is one line on stderr and exit status 2."""
    if args.action != "leaderboard":
        print(f"t6d bench: folders ({' '.join(args.folders)}) are for 't6d bench leaderboard DIR [DIR ...]'",
              file=sys.stderr)
        return 2
    from benchmark.leaderboard import leaderboard, write_leaderboard

    done = from_folders(args, "leaderboard", leaderboard, write_leaderboard)
    if isinstance(done, int):
        return done
    board, paths = done
    for r in board.table.to_dict("records"):
        print(f"{r['rank']:3d}  {r['estimator']:32s} {100 * r['success_rate']:5.1f} % "
              f"[{100 * r['ci95_lo']:.1f}, {100 * r['ci95_hi']:.1f}]  AUC ADD(-S) {100 * r['auc_add_s']:.1f} %")
    print(f"{len(board.table)} estimators on {board.episodes} shared episodes; written: "
          + ", ".join(str(p) for p in paths))
    return 0


def from_folders(args: argparse.Namespace, verb: str, build, write, hint: str = ""):
    """A ``t6d bench VERB DIR [DIR ...]`` run on finished folders: ``build(folders)`` (every check
    before an output folder is made; its ``LeaderboardError`` one line on stderr), written by
    ``write(result, out)`` into ``--out`` (default: ``VERB/`` in the first folder). Returns
    ``(result, paths written)``, or the exit status 2 after a bad input."""
    if not args.folders:
        print(f"t6d bench {verb}: no folder given: t6d bench {verb} DIR [DIR ...] [--out D]{hint}", file=sys.stderr)
        return 2
    from benchmark.leaderboard import LeaderboardError
    from cli.args import writable_folder

    try:
        result = build(args.folders)
    except LeaderboardError as e:
        print(f"t6d bench {verb}: {e}", file=sys.stderr)
        return 2
    out = args.out if args.out is not None else str(Path(args.folders[0]) / verb)
    return result, write(result, writable_folder(out))
