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
(:meth:`Clear.run`) runs the sequences in rounds: every sequence's next attempt, then the next,
until all have ended.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, ClassVar

from benchmark.scenarios.base import Option, Task
from sim.values import positive_int

SEQUENCE_ENDS = ("cleared", "two_failures", "max_attempts", "no_target", "unstable")


@dataclass(frozen=True)
class Clear(Task):
    """Attempt ``attempt`` (0 first) of clearing a pile; ``pile_state``: the ``envs.pile.PileState``
    JSON the previous attempt left ("" for the first; not part of the key: the attempt's index and
    the sequence's seed are); ``max_attempts``: the sequence's limit (0: the pile's objects + 2)."""

    name: ClassVar[str] = "clear"
    summary: ClassVar[str] = ("pick a pile's objects one after another until the table is empty, two attempts in a "
                              "row fail or --max-attempts are made -- one record per attempt")
    single_attempt: ClassVar[bool] = False
    key_word: ClassVar[str | None] = "clear"
    options: ClassVar[tuple[Option, ...]] = (
        Option("--max-attempts", type=positive_int, metavar="N", help="clear: attempts per pile (default: its objects + 2)"),)

    attempt: int = 0
    pile_state: str = ""
    max_attempts: int = 0

    def problem(self, scenario) -> str | None:
        if not scenario.scene.many_objects:
            return "task clear clears a pile: it needs scene clutter"
        return None

    def key_fragment(self) -> str:
        return f"|attempt={self.attempt}"

    def record_fields(self) -> dict[str, Any]:
        return {"task": self.name, "attempt": int(self.attempt)}

    def first(self) -> Task:
        return replace(self, attempt=0, pile_state="")

    def reset_args(self, args: dict[str, Any]) -> dict[str, Any]:
        if not self.pile_state:
            return args
        from envs.pile import PileState

        return {"seed": PileState.from_json(self.pile_state).rng_seed,
                "options": {**args["options"], "pile_state": self.pile_state}}

    def attempt_seed(self, seed: int) -> list[int]:
        """The seed (``numpy.random.default_rng``'s) of the draws after this attempt of the pile of
        ``seed``: the next target and the next attempt's scene generator."""
        return [int(seed), int(self.attempt) + 1]

    def finish(self, record, spec, world):
        """The record with its clearing fields, from the world right after the attempt: failures in a
        row, objects left, the sequence's limit and why it ends (or the pile state the next attempt
        starts from)."""
        return record.with_fields(**self.sequence_fields(record.to_dict(), spec.seed, world))

    def sequence_fields(self, record: dict, seed: int, world) -> dict:
        from envs.pile import PileState

        previous = PileState.from_json(self.pile_state).failures if self.pile_state else 0
        failures = 0 if record["success"] else previous + 1
        max_attempts = self.max_attempts or int(record.get("n_objects") or 0) + 2
        out = dict(failures=failures, max_attempts=max_attempts, pile_state=None)
        if record["outcome"] == "unstable" or failures >= 2 or self.attempt + 1 >= max_attempts:
            left = sorted(world.scene.objects[k].obj_id for k in world.kept_after_attempt())
            end = "unstable" if record["outcome"] == "unstable" else "two_failures" if failures >= 2 else "max_attempts"
            return dict(out, objects_left=len(left), left_obj_ids=left, sequence_end=end)
        state = world.pile_state_after(self.attempt_seed(seed), failures)
        end = "cleared" if not state.obj_ids else "no_target" if state.target < 0 else None
        return dict(out, objects_left=len(state.obj_ids), left_obj_ids=sorted(state.obj_ids), sequence_end=end,
                    pile_state=None if end else state.to_json())

    @classmethod
    def run(cls, specs: list, out: str | os.PathLike, episode_fn, **grid_kwargs) -> list[dict]:
        """Run (or resume) the clearing sequences whose first attempts are ``specs`` into ``out``,
        round after round (``benchmark.runner.run_grid`` per round); returns every attempt's record."""
        from benchmark.runner import read_records, run_grid

        progress = grid_kwargs.pop("progress", True)
        round_index = 0
        while True:
            todo, keys = pending_attempts(specs, {r["key"]: r for r in read_records(out)})
            if not todo:
                break
            if progress:
                print(f"clearing: round {round_index + 1}, {len(todo)} sequences at attempts "
                      f"{sorted({s.task.attempt for s in todo})}", flush=True)
            run_grid(todo, Path(out), episode_fn, progress=progress, **grid_kwargs)
            round_index += 1
        _, keys = pending_attempts(specs, {r["key"]: r for r in read_records(out)})
        return [r for r in read_records(out) if r["key"] in keys]


def next_attempt(spec, record: dict):
    """The episode (``benchmark.grid.EpisodeSpec``) after ``spec`` given its record, or None when
    the sequence ended."""
    if record.get("sequence_end") or not record.get("pile_state"):
        return None
    task = replace(spec.task, attempt=spec.task.attempt + 1, pile_state=record["pile_state"],
                   max_attempts=int(record["max_attempts"]))
    return replace(spec, task=task)


def pending_attempts(first: list, by_key: dict[str, dict]) -> tuple[list, set[str]]:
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
