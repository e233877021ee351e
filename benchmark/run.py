"""``run_benchmark``: a grid of episodes run (or resumed) into a folder, then its report.

The episodes run in worker processes (:mod:`benchmark.worker`) through the backends of
:mod:`benchmark.runner`; the report is :mod:`benchmark.report`'s.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

from benchmark.grid import EpisodeSpec
from benchmark.report import record_gripper, write_report
from benchmark.runner import read_records
from benchmark.worker import init_worker, run_episode
from envs.errors import EnvConfigError
from envs.robots.geometry import ROBOTIQ_2F85, HandGeometry
from envs.robots.gripper import resolve_gripper


def run_benchmark(specs: list[EpisodeSpec], out: str | Path, workers: int = 1, backend: str = "local",
                  models_dir: str | None = None, device: str = "cpu", ray_address: str | None = None,
                  progress: bool = True, robot: str = "2f85", gripper: str = "auto", report: bool = True,
                  library=None, gripper_model: str = "2f85", record=None) -> dict:
    """Run (or resume) the grid into ``out`` and write its report (``report=False``: not, and
    return {} -- the tolerance study's intermediate rounds); returns the summary.

    ``gripper`` (``envs.world_config.WorldConfig.gripper``: where model ``gripper_model`` comes from) is
    resolved here, once: the workers get the
    gripper found (no second lookup, no second fallback warning), and so is which objects have no
    grasp set (one warning per object and run, not one per worker). A folder holds one robot's
    and one gripper's records: resuming it with another is an error. ``library``: the object
    library this process already holds (the command line's), so it is not loaded again here.
    ``record``: (``benchmark.recording.RecordChoice``, folder) -- the episodes whose Rerun recordings the
    workers keep. Every spec of the grid is kept in ``out/episodes.jsonl`` (key -> spec and the run's
    robot and gripper), so ``t6d bench show`` can re-run any episode from its key."""
    found = resolve_gripper(gripper, hand=gripper_model)
    existing = read_records(out)
    others = sorted({r.get("robot", "2f85") for r in existing} - {robot})
    if others:
        raise EnvConfigError(f"{out}: holds records of robot {others}, not {robot!r}; use another --out")
    others = sorted({record_gripper(r) for r in existing} - {found.label})
    if others:
        raise EnvConfigError(f"{out}: holds records of gripper {others}, not {found.label!r}; use another --out")
    if models_dir:  # as this process sees it: a worker's working directory may be another (Ray)
        models_dir = str(Path(models_dir).expanduser().absolute())
    write_episodes(out, specs, robot=robot, gripper=found.kind, gripper_model=gripper_model)
    initializer = partial(init_worker, models_dir, device, 1, robot, found.kind, gripper_model=gripper_model, record=record,
                          reported_ungraspable=report_ungraspable_targets(specs, models_dir, library, found.geometry))
    kwargs = dict(workers=workers, backend=backend, ray_address=ray_address, progress=progress, initializer=initializer)
    by_task: dict[type, list[EpisodeSpec]] = {}
    for spec in specs:
        by_task.setdefault(type(spec.task), []).append(spec)
    records = [r for task, group in by_task.items() for r in task.run(group, out, run_episode, **kwargs)]
    return write_report(records, out) if report else {}


EPISODES_FILE = "episodes.jsonl"


def write_episodes(out: str | Path, specs: list[EpisodeSpec], **machine) -> None:
    """Add ``specs`` not yet in ``out/episodes.jsonl`` (one JSON line each: ``key``, ``spec`` as
    ``EpisodeSpec.to_dict``, and the ``machine`` setting the workers get: robot, gripper source and model)."""
    import json

    path = Path(out) / EPISODES_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    known = set(read_episodes(out))
    with path.open("a") as f:
        for spec in specs:
            if spec.key not in known:
                known.add(spec.key)
                f.write(json.dumps({"key": spec.key, "spec": spec.to_dict(), **machine}) + "\n")


def read_episodes(out: str | Path) -> dict[str, dict]:
    """``out/episodes.jsonl`` as key -> its line ({} when the run has none)."""
    import json

    path = Path(out) / EPISODES_FILE
    if not path.is_file():
        return {}
    return {line["key"]: line for line in map(json.loads, path.read_text().splitlines()) if line}


def report_ungraspable_targets(specs: list[EpisodeSpec], models_dir: str | None, library=None,
                               hand: HandGeometry = ROBOTIQ_2F85) -> tuple[str, ...]:
    """The objects of ``specs`` (single scenes' targets, piles' pools) that the gripper ``hand``
    cannot grasp,
    warned about here, once each; their grasp sets (and these verdicts) are then in the disk
    cache for the workers. A driver that does not have the models (a Ray cluster whose nodes
    hold the data, ``docs/ray.md``) decides nothing: the workers do, and each says what it finds."""
    from envs.grasp_sets import ungraspable_objects
    from envs.world_config import WorldConfig
    from sim.errors import SimError
    from sim.objects import ObjectLibrary

    ids = sorted({i for s in specs for i in s.scene.objects()})
    if not ids:
        return ()
    if library is None:
        try:
            library = ObjectLibrary.load(models_dir) if models_dir else ObjectLibrary.from_env()
        except SimError:
            return ()
    return tuple(ungraspable_objects([library.by_id(i) for i in ids], WorldConfig().grasp_set, hand))
