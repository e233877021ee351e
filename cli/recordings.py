"""The recordings of ``t6d bench``: ``--record`` / ``--record-dir`` read against the grid, and ``t6d bench
show DIR KEY``, the Rerun recording of one episode of a run.

A recorded episode (``t6d bench --record``) is found in the run's recordings; any other is re-run from
its key -- the spec ``DIR/episodes.jsonl`` keeps for it, with the run's robot and gripper -- with a
recorder attached, and the re-run's record is checked against the stored one (every field but the wall
times): an episode is a pure function of its key, so a difference means the tree or the data changed
since the run. The recording is written (``--record-dir``, default ``DIR/recordings``) and its path
printed with the command that opens it; nothing here spawns a viewer.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path



def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--record`` and ``--record-dir`` (``t6d bench``)."""
    parser.add_argument("--record", default=None, metavar="failures|all|KEY[,KEY...]",
                        help="save a Rerun recording (.rrd, on the episode's sim-time timeline) of every failed "
                             "episode, of all, or of the episodes of these keys (benchmark.recording; needs rerun-sdk: "
                             'pip install -e ".[viz]"); the run never opens a viewer')
    parser.add_argument("--record-dir", default=None, metavar="D",
                        help="where --record (and show) writes recordings (default OUT/recordings)")


def record_choice(args: argparse.Namespace, specs):
    """``--record`` read against the grid's keys, and where its recordings go, or None; rerun-sdk
    missing, or a value neither ``failures``, ``all`` nor the grid's keys: a ``ValueError`` in one line."""
    if args.record is None:
        if args.record_dir is not None:
            raise ValueError("--record-dir is where --record writes: give --record failures|all|KEY too")
        return None
    from benchmark.recording import RecordChoice, RecordingError, require_rerun

    if args.study or args.action == "export":
        raise ValueError("--record records a run's episodes (not --study or export)")
    try:
        require_rerun()
        choice = RecordChoice.parse(args.record, [s.key for s in specs])
    except RecordingError as e:
        raise ValueError(str(e)) from None
    return choice, str(Path(args.record_dir) if args.record_dir else Path(args.out) / "recordings")




def run(args: argparse.Namespace) -> int:
    try:
        path, same = show(args)
    except (ValueError, OSError) as e:
        print(f"t6d bench show: {e}", file=sys.stderr)
        return 2
    if same is not None:
        print("re-run: the record is the stored one" if same else
              "re-run: the record differs from the stored one (the tree or the data changed since the run)")
    print(f"recording: {path}\nopen it with: rerun {path}")
    return 0 if same is not False else 1


def show(args: argparse.Namespace) -> tuple[Path, bool | None]:
    """(the recording's path, whether the re-run's record equals the stored one -- None when the
    episode was recorded already and not re-run). A ``ValueError`` in one line for a bad folder or key."""
    from benchmark.recording import RecordChoice, RecordingError, recording_path, require_rerun
    from benchmark.run import read_episodes
    from benchmark.runner import read_records

    if len(args.folders) != 2:
        raise ValueError("show takes a run's folder and an episode's key: t6d bench show DIR KEY")
    folder, key = Path(args.folders[0]), args.folders[1]
    if not folder.is_dir():
        raise ValueError(f"{folder}: no such run folder")
    out = Path(args.record_dir) if args.record_dir else folder / "recordings"
    path = recording_path(out, key)
    if path.is_file():
        return path, None
    stored = {r["key"]: r for r in read_records(folder)}
    if key not in stored:
        near = sorted(stored)[:3]
        raise ValueError(f"{key!r} is not an episode of {folder}" + (f" (its keys look like {near[0]!r})" if near else ""))
    episodes = read_episodes(folder)
    if key not in episodes:
        raise ValueError(f"{folder} keeps no spec for {key!r} (runs before episodes.jsonl existed cannot be re-run "
                         "from a key: run the grid again with --record)")
    try:
        require_rerun()
    except RecordingError as e:
        raise ValueError(str(e)) from None
    line = episodes[key]
    from benchmark.grid import TIMING_FIELDS, EpisodeSpec
    from benchmark.worker import init_worker, run_episode

    spec = EpisodeSpec.from_dict(line["spec"])
    if not spec.task.single_attempt:
        raise ValueError(f"{key!r} is an attempt of a sequence (--task {spec.task.name}): its scene depends on the "
                         "attempts before it; record the run with --record instead")
    init_worker(args.models_dir, args.device, 1, line.get("robot", "2f85"), line.get("gripper", "auto"),
                gripper_model=line.get("gripper_model", "2f85"), record=(RecordChoice("keys", frozenset([key])), str(out)))
    again = run_episode(spec)
    before = {k: v for k, v in stored[key].items() if k not in TIMING_FIELDS}
    after = {k: v for k, v in again.items() if k not in TIMING_FIELDS}
    return path, before == after
