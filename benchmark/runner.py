"""Running the benchmark grid: records streamed to JSONL, resumable, local or Ray backends.

``run_grid(specs, out, episode_fn)`` runs every episode not yet in ``out/records.jsonl``
and appends each record as it finishes (one JSON line, flushed): a killed run resumes
without redoing or duplicating episodes. ``episode_fn(spec) -> dict`` must be a module-level
function (picklable) that builds what it needs once per process; ``initializer()`` runs once
in every worker process first.

Backends: ``local`` (``workers`` spawned processes; 1 = this process) and ``ray``
(``sim.ray_pool.RayPool``: one Ray actor per CPU of the cluster, each running ``initializer``
once and then episode after episode; a new local instance of ``workers`` CPUs on 127.0.0.1, or
``ray_address`` to join a cluster). Either way the records come back to this process, which
alone writes them. The records are the same whichever backend and however many workers, but
for the timing fields (``benchmark.grid.TIMING_FIELDS``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable
from pathlib import Path

from typing import Protocol


class EpisodeSpec(Protocol):
    """What the runner needs of an episode (``benchmark.grid.EpisodeSpec``): its key. The runner
    does not import the grid, so the scenario types, which run their episodes through it, can."""

    @property
    def key(self) -> str: ...

RECORDS = "records.jsonl"


def read_records(out: str | os.PathLike) -> list[dict]:
    """The records written so far; a line cut short by a kill is dropped (and redone)."""
    path = Path(out) / RECORDS
    if not path.is_file():
        return []
    records = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                continue  # a partial last line
    seen, unique = set(), []
    for r in records:
        if r["key"] not in seen:
            seen.add(r["key"])
            unique.append(r)
    return unique


def _truncate_partial_line(path: Path) -> None:
    """Drop a partial last line (a kill mid-write), so appends start on a fresh line."""
    if not path.is_file() or path.stat().st_size == 0:
        return
    data = path.read_bytes()
    if not data.endswith(b"\n"):
        path.write_bytes(data[: data.rfind(b"\n") + 1])


def run_grid(specs: list[EpisodeSpec], out: str | os.PathLike, episode_fn: Callable[[EpisodeSpec], dict],
             workers: int = 1, backend: str = "local", ray_address: str | None = None, progress: bool = True,
             initializer: Callable[[], None] | None = None) -> list[dict]:
    """Run the episodes of ``specs`` missing from ``out``; returns every record of ``specs``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / RECORDS
    _truncate_partial_line(path)
    wanted = {s.key for s in specs}
    existing = [r for r in read_records(out) if r["key"] in wanted]
    done = {r["key"] for r in existing}
    todo = [s for s in specs if s.key not in done]
    results = stream_episodes(todo, episode_fn, workers, backend, ray_address, initializer)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(specs), initial=len(specs) - len(todo), desc="episodes", unit="ep", dynamic_ncols=True)
    successes = sum(bool(r.get("success", False)) for r in existing)
    with open(path, "a", encoding="utf-8") as f:
        for record in results:
            f.write(json.dumps(record, sort_keys=True) + "\n")
            f.flush()
            os.fsync(f.fileno())
            successes += bool(record.get("success", False))
            if bar is not None:
                bar.update(1)
                bar.set_postfix(success=f"{successes / max(bar.n, 1):.0%}")
    if bar is not None:
        bar.close()
    return [r for r in read_records(out) if r["key"] in wanted]


def stream_episodes(todo: list[EpisodeSpec], episode_fn: Callable[[EpisodeSpec], dict], workers: int = 1,
                    backend: str = "local", ray_address: str | None = None,
                    initializer: Callable[[], None] | None = None) -> Iterable[dict]:
    """The records of the episodes ``todo`` as they finish, on ``backend`` (module docstring);
    nothing written (``run_grid`` writes them; ``perf/ray_overhead.py`` times them)."""
    if backend == "local":
        return _run_local(todo, episode_fn, workers, initializer)
    if backend == "ray":
        return _run_ray(todo, episode_fn, workers, ray_address, initializer)
    raise ValueError(f"backend must be 'local' or 'ray', found {backend!r}")


def _run_local(todo: list[EpisodeSpec], episode_fn, workers: int, initializer) -> Iterable[dict]:
    if workers <= 1 or len(todo) <= 1:
        if initializer:
            initializer()
        return (episode_fn(s) for s in todo)
    import multiprocessing as mp

    # spawn: each worker makes its own OpenGL context and torch runtime from a clean process.
    pool = mp.get_context("spawn").Pool(workers, initializer=initializer)

    def stream():
        try:
            yield from pool.imap_unordered(episode_fn, todo)
        finally:
            pool.terminate()
            pool.join()

    return stream()


def _run_ray(todo: list[EpisodeSpec], episode_fn, workers: int, address: str | None, initializer) -> Iterable[dict]:
    if not todo:
        return iter(())
    from sim.ray_pool import RayPool

    pool = RayPool(initializer, address=address, workers=workers, label=lambda spec: f"episode {spec.key!r}")

    def stream():
        with pool:
            yield from pool.imap_unordered(episode_fn, todo)

    return stream()
