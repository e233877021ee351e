"""The tolerance study's preset grid (``t6d bench --study tolerance``), run in rounds.

Every available object; the oracle, then each structured noise family of
:data:`STUDY_FAMILIES` (``t6d.estimators.StructuredNoiseEstimator``: an error of exactly the
level in one component) at the five levels of its unit (:data:`STUDY_LEVELS`), on
:func:`study_seed_count` seeds -- enough for a 95 % Wilson interval of +-15 points at 90 %
success.

The grid runs in two rounds: the oracle first (with any ``--estimator`` given beside the
study), then every family at every level for each object the oracle lifted at least once; an
object whose oracle never succeeds gets no family (it has no tolerance, and its scenes rank no
estimator). Every level runs on every seed, even past the level where success reached 0, so
that the rank correlation compares all estimators on the same scenes. Round 1's episodes follow
from round 0's records, so a killed study resumes exactly where it stopped, like every
benchmark run (``benchmark.runner``).
"""

from __future__ import annotations

from pathlib import Path

from benchmark.grid import EstimatorSpec, build_grid
from t6d.estimators import noise_family_unit

# Each structured family alone (combinations are available through --noise, not in the preset).
STUDY_FAMILIES = ("ray", "lateral", "rot_x", "rot_y", "rot_z", "rot_close", "rot_approach")
# Five levels per unit, up to errors where the oracle's grasps fail (translations [mm], rotations [deg]).
STUDY_LEVELS = {"mm": (5.0, 10.0, 15.0, 25.0, 40.0), "deg": (5.0, 10.0, 20.0, 35.0, 60.0)}
# The preset's precision: a 95 % Wilson interval no wider than 2 STUDY_HALF_WIDTH at STUDY_RATE.
STUDY_RATE, STUDY_HALF_WIDTH = 0.9, 0.15


def study_seed_count(rate: float = STUDY_RATE, half_width: float = STUDY_HALF_WIDTH) -> int:
    """The fewest episodes n whose 95 % Wilson interval around a success rate of ``rate`` is at
    most ``2 half_width`` wide (17 for 90 % and +-15 points: [67.8, 97.5] %; the interval is
    skewed, so its lower side is the longer, 22 points)."""
    from benchmark.stats import wilson_interval

    for n in range(1, 10_000):
        lo, hi = wilson_interval(rate * n, n)
        if hi - lo <= 2 * half_width:
            return n
    raise ValueError(f"no n below 10000 gives +-{half_width} at {rate}")


def family_levels(family: str) -> tuple[float, ...]:
    return STUDY_LEVELS[noise_family_unit(family)]


def n_rounds() -> int:
    return 2


def round_estimators(records: list[dict], obj_ids: list[int], round_index: int) -> dict[int, list[EstimatorSpec]]:
    """Object -> the estimators of round ``round_index`` (0: the oracle; 1: every family at every
    level, for the objects whose oracle records of round 0 have a success)."""
    if round_index == 0:
        return {o: [EstimatorSpec("oracle")] for o in obj_ids}
    lifted = {r["obj_id"] for r in records if r.get("kind") == "oracle" and r["success"]}
    specs = [EstimatorSpec("noisy", family=f, level=lv) for f in STUDY_FAMILIES for lv in family_levels(f)]
    return {o: specs for o in obj_ids if o in lifted}


def clutter_round_specs(records: list[dict], pool: list[int], seeds: list[int], round_index: int,
                        **grid_kwargs) -> list:
    """Clutter's rounds (``--study tolerance --scene clutter``): each seed is a pile whose target
    the pile's rule draws, so the rounds go by pile, not by object -- round 0 the oracle on every
    pile, round 1 every family at every level on each pile the oracle's grasp lifted."""
    if round_index == 0:
        return build_grid([EstimatorSpec("oracle")], pool, seeds, **grid_kwargs)
    lifted = sorted({r["seed"] for r in records if r.get("kind") == "oracle" and r["success"]})
    specs = [EstimatorSpec("noisy", family=f, level=lv) for f in STUDY_FAMILIES for lv in family_levels(f)]
    return build_grid(specs, pool, lifted, **grid_kwargs)


def run_tolerance_study(out: str | Path, obj_ids: list[int], seeds: list[int], *, depth_noise: str = "kinect",
                        rgb_noise: str = "d435", scenario=None, extra_specs=(), progress: bool = True,
                        **run_kwargs) -> dict:
    """Run (or resume) the study into ``out`` round by round and write its report; returns the
    summary. ``extra_specs``: more episodes (other estimators on the same objects and seeds, for
    the rank correlation), run with round 0. ``scenario`` (``benchmark.scenarios``; default single
    scenes, picks): with a pile, ``obj_ids`` is the pool, each seed a pile (:func:`clutter_round_specs`). ``run_kwargs`` go to
    ``benchmark.run.run_benchmark`` (workers, backend, ray_address, robot, gripper, models_dir,
    device)."""
    from benchmark.report import write_report
    from benchmark.runner import read_records
    from benchmark.run import run_benchmark

    piles = scenario is not None and scenario.scene.many_objects
    keys: set[str] = set()  # the study's episodes: its report covers these, not other runs in ``out``
    for k in range(n_rounds()):
        done = [r for r in read_records(out) if r["key"] in keys]
        if piles:
            specs = clutter_round_specs(done, obj_ids, seeds, k, depth_noise=depth_noise, rgb_noise=rgb_noise,
                                        scenario=scenario)
            by_object = {"piles": sorted({s.estimator for s in specs}, key=str)}
        else:
            by_object = round_estimators(done, obj_ids, k)
            specs = [s for o, ests in by_object.items() for s in build_grid(ests, [o], seeds, depth_noise=depth_noise,
                                                                               rgb_noise=rgb_noise)]
        if k == 0:
            specs += [s for s in extra_specs if s not in specs]
        keys |= {s.key for s in specs}
        if progress:
            grid = (f"{len(by_object['piles'])} estimators on piles" if piles else
                    f"{sum(map(len, by_object.values()))} (object, estimator) pairs x {len(seeds)} seeds")
            print(f"study round {k + 1}/{n_rounds()}: {len(specs)} episodes ({grid})", flush=True)
        if specs:
            run_benchmark(specs, out, progress=progress, report=False, **run_kwargs)
    return write_report([r for r in read_records(out) if r["key"] in keys], out)


def planned_episodes(n_objects: int, n_seeds: int) -> int:
    """The study's size when the oracle lifts every object at least once."""
    return n_objects * n_seeds * (1 + sum(len(family_levels(f)) for f in STUDY_FAMILIES))


__all__ = ["STUDY_FAMILIES", "STUDY_LEVELS", "study_seed_count", "round_estimators", "run_tolerance_study",
           "planned_episodes"]
