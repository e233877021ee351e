"""Clearing a table (``t6d bench --task clear``): pick the objects of a pile one after another,
as VGN's and SceneReplica's protocols do, one record per attempt.

A sequence is one (estimator, pile seed). Before each pick the pile is rendered and estimated
afresh; the target is drawn by the pile's target rule (``envs.pile``) among the objects left;
after it every object lifted or off the table is removed and the rest settle where they lay.
The sequence ends when the table is empty (``cleared``), two attempts in a row failed
(``two_failures``), ``max_attempts`` (default: the pile's objects + 2) were made, no object left
qualifies as a target (``no_target``), or physics diverged (``unstable``).

Resume works per attempt: each attempt's record carries the pile it left
(``envs.pile.PileState`` as JSON, written with ``repr`` floats), so the next attempt is a
function of that record -- run now or after a restart, in this process or another. The runner
(:func:`run_clearing`) runs the sequences in rounds: every sequence's next attempt, then the
next, until all have ended.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

from benchmark.grid import EpisodeSpec

SEQUENCE_ENDS = ("cleared", "two_failures", "max_attempts", "no_target", "unstable")


def attempt_seed(spec: EpisodeSpec) -> list[int]:
    """The seed (``numpy.random.default_rng``'s) of the draws after attempt ``spec.attempt``:
    the next target and the next attempt's scene generator."""
    return [int(spec.seed), int(spec.attempt) + 1]


def end_of_sequence(record: dict, spec: EpisodeSpec, world) -> dict:
    """The clearing fields of an attempt's ``record`` (``benchmark.record.EpisodeRecord`` as a
    dict), from the world right after the attempt: failures in a row, objects left, the
    sequence's limit and why it ends (or the pile state the next attempt starts from)."""
    from envs.pile import PileState

    previous = PileState.from_json(spec.pile_state).failures if spec.pile_state else 0
    failures = 0 if record["success"] else previous + 1
    max_attempts = spec.max_attempts or int(record.get("n_objects") or 0) + 2
    out = dict(failures=failures, max_attempts=max_attempts, pile_state=None)
    if record["outcome"] == "unstable" or failures >= 2 or spec.attempt + 1 >= max_attempts:
        left = sorted(world.scene.objects[k].obj_id for k in world.kept_after_attempt())
        end = "unstable" if record["outcome"] == "unstable" else "two_failures" if failures >= 2 else "max_attempts"
        return dict(out, objects_left=len(left), left_obj_ids=left, sequence_end=end)
    state = world.pile_state_after(attempt_seed(spec), failures)
    end = "cleared" if not state.obj_ids else "no_target" if state.target < 0 else None
    return dict(out, objects_left=len(state.obj_ids), left_obj_ids=sorted(state.obj_ids), sequence_end=end,
                pile_state=None if end else state.to_json())


def next_attempt(spec: EpisodeSpec, record: dict) -> EpisodeSpec | None:
    """The attempt after ``spec`` given its record, or None when the sequence ended."""
    if record.get("sequence_end") or not record.get("pile_state"):
        return None
    return replace(spec, attempt=spec.attempt + 1, pile_state=record["pile_state"],
                   max_attempts=int(record["max_attempts"]))


def pending_attempts(first: list[EpisodeSpec], by_key: dict[str, dict]) -> tuple[list[EpisodeSpec], set[str]]:
    """For each sequence (its first attempt in ``first``): the next attempt not yet in ``by_key``
    (records by key), or none when it ended; and the keys of every attempt recorded so far."""
    todo, keys = [], set()
    for spec in first:
        while spec is not None and spec.key in by_key:
            keys.add(spec.key)
            spec = next_attempt(spec, by_key[spec.key])
        if spec is not None:
            todo.append(spec)
    return todo, keys


def run_clearing(first: list[EpisodeSpec], out: str | os.PathLike, episode_fn, **grid_kwargs) -> list[dict]:
    """Run (or resume) the clearing sequences whose first attempts are ``first`` into ``out``,
    round after round (``benchmark.runner.run_grid`` per round); returns every attempt's record."""
    from benchmark.runner import read_records, run_grid

    progress = grid_kwargs.pop("progress", True)
    round_index = 0
    while True:
        todo, keys = pending_attempts(first, {r["key"]: r for r in read_records(out)})
        if not todo:
            break
        if progress:
            print(f"clearing: round {round_index + 1}, {len(todo)} sequences at attempts "
                  f"{sorted({s.attempt for s in todo})}", flush=True)
        run_grid(todo, Path(out), episode_fn, progress=progress, **grid_kwargs)
        round_index += 1
    _, keys = pending_attempts(first, {r["key"]: r for r in read_records(out)})
    return [r for r in read_records(out) if r["key"] in keys]
