"""Success across tasks on the same episodes (``t6d bench tasks DIR [DIR ...]``): how much more a task
that needs the pose (a place, an insertion) loses than the pick when the pose gets worse.

**Episodes.** The same scene and seed run as a pick, a place and an insertion is one episode: a
record's episode is its key without the estimator's parts (``benchmark.leaderboard.folder_records``)
and without the task's (``|task=...``, an insertion's ``|clearance=...``). The task of a record is
its ``task``, an insertion with its clearance (``insert 10 mm``). Every (task, estimator) is taken on
the episodes all of them ran (the *shared* ones); folders whose setups differ in anything but the
task are refused in one line (``benchmark.leaderboard.check_setups``).

**Estimators** keep the order of their first appearance in the folders (a sweep's grid order: the
oracle, then increasing noise). **Per task**: success with its 95 % Wilson interval; each step
between neighbours in that order, the *drop* (the first's rate less the second's) with Newcombe's
paired 95 % interval (``benchmark.stats.paired_difference``), and whether the task is monotone
(no step rises beyond its interval: a rise of a point between the oracle and a 2 mm / 2 deg noise
is the episodes' chance, not a broken order). **Against the reference task** (the pick by default) for every other task and
step: the difference of the two drops and their ratio, each with a 95 % percentile interval from
resampling the shared episodes (the same resample for both tasks: their outcomes are paired by
episode; 2,000 resamples, seeded). A ratio's interval is unbounded (None) when a resample's
reference drop is 0 or of the other sign; the difference is always defined. Rates, drops and
differences are fractions in [0, 1].
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.leaderboard import (SETUP_FIELDS, LeaderboardError, check_setups, folder_records, merged_records,
                                   write_all)
from benchmark.stats import paired_difference, wilson_interval

_TASK_FRAGMENT = re.compile(r"\|task=[^|]*|\|clearance=[^|]*")
TASK_SETUP_FIELDS = tuple(f for f in SETUP_FIELDS if f != "task")
FILES = ("tasks.md", "tasks.csv", "steps.csv", "ratios.csv")


class TaskSweepError(LeaderboardError):
    """Folders that make no cross-task comparison: its one line."""


@dataclass(frozen=True)
class TaskSweep:
    """``table``: success per (task, estimator); ``steps``: each task's drops between neighbouring
    estimators; ``ratios``: every other task's drops against the ``reference`` task's."""

    folders: tuple[str, ...]
    setup: dict[str, str]
    reference: str
    tasks: tuple[str, ...]
    estimators: tuple[str, ...]
    episodes: int
    table: pd.DataFrame
    steps: pd.DataFrame
    ratios: pd.DataFrame


def task_of(task: str, clearance) -> str:
    """A record's task as the sweep names it: ``pick``, ``place``, ``insert 10 mm``."""
    if task == "insert" and clearance is not None and not (isinstance(clearance, float) and math.isnan(clearance)):
        return f"insert {float(clearance):g} mm"
    return str(task)


def _records(folders: list[str]) -> tuple[pd.DataFrame, dict[str, str]]:
    """The folders' records, each with its ``task_name`` and its episode across tasks (``across``),
    and the setup they share (``benchmark.leaderboard.check_setups``, the task aside)."""
    frames = {f: folder_records(f) for f in folders}
    setup = check_setups(frames, TASK_SETUP_FIELDS)
    df = merged_records(pd.concat(list(frames.values()), ignore_index=True))
    clearance = df["insert_clearance_mm"] if "insert_clearance_mm" in df else [None] * len(df)
    df["task_name"] = [task_of(t, c) for t, c in zip(df["task"], clearance)]
    df["across"] = [_TASK_FRAGMENT.sub("", e) for e in df["episode"]]
    return df, setup


def _drop_samples(a: np.ndarray, b: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """(n_boot,) rate of ``a`` less rate of ``b`` on each resample ``idx`` (n_boot, n) of episodes."""
    return a[idx].mean(axis=1) - b[idx].mean(axis=1)


def _interval(values: np.ndarray) -> tuple[float, float]:
    lo, hi = np.percentile(values, [2.5, 97.5])
    return float(lo), float(hi)


def task_sweep(folders: list[str], reference: str = "pick", n_boot: int = 2000, seed: int = 0) -> TaskSweep:
    """The comparison of the records in ``folders`` (module docstring); :class:`TaskSweepError` for
    folders that make none."""
    folders = list(dict.fromkeys(str(f) for f in folders))
    try:
        df, setup = _records(folders)
    except LeaderboardError as e:
        raise TaskSweepError(str(e)) from None
    tasks = list(dict.fromkeys(df["task_name"]))
    estimators = list(dict.fromkeys(df["estimator"]))
    if reference not in tasks:
        raise TaskSweepError(f"no {reference} records in {', '.join(folders)} (tasks found: {', '.join(tasks)}): "
                             "give a folder of the reference task too")
    if len(tasks) < 2:
        raise TaskSweepError(f"one task only ({tasks[0]}) in {', '.join(folders)}: the comparison needs two or more "
                             "(t6d bench leaderboard ranks estimators on one)")
    if len(estimators) < 2:
        raise TaskSweepError(f"one estimator only ({estimators[0]}): a drop needs two (a noise sweep, say)")
    ran = {(t, e): set(g["across"]) for (t, e), g in df.groupby(["task_name", "estimator"], sort=False)}
    missing = [f"{e} on {t}" for t in tasks for e in estimators if (t, e) not in ran]
    if missing:
        raise TaskSweepError(f"not every estimator ran every task ({', '.join(missing[:3])} missing): run the "
                             "same --estimator and --noise for each task")
    shared = sorted(set.intersection(*ran.values()))
    if not shared:
        raise TaskSweepError("no episode was run by every estimator on every task: run them on the same objects "
                             "and seeds")
    df = df[df["across"].isin(set(shared))]
    success = {(t, e): g.set_index("across").loc[shared, "success"].to_numpy(dtype=bool)
               for (t, e), g in df.groupby(["task_name", "estimator"], sort=False)}
    table = []
    for t in tasks:
        for e in estimators:
            k, n = int(success[t, e].sum()), len(shared)
            lo, hi = wilson_interval(k, n)
            table.append({"task": t, "estimator": e, "episodes": n, "successes": k, "success_rate": k / n,
                          "ci95_lo": lo, "ci95_hi": hi})
    steps = []
    for t in tasks:
        for first, second in zip(estimators, estimators[1:]):
            d = paired_difference(success[t, first], success[t, second])
            steps.append({"task": t, "first": first, "second": second, "episodes": d["episodes"],
                          "drop": d["difference"], "ci95_lo": d["ci95"][0], "ci95_hi": d["ci95"][1]})
    steps = pd.DataFrame(steps)
    rises = steps["ci95_hi"] < 0  # a rise its paired interval cannot explain away
    steps["monotone_task"] = ~rises.groupby(steps["task"]).transform("any")
    idx = np.random.default_rng(seed).integers(0, len(shared), size=(n_boot, len(shared)))
    ratios = []
    for t in tasks:
        if t == reference:
            continue
        for first, second in zip(estimators, estimators[1:]):
            ref = _drop_samples(success[reference, first], success[reference, second], idx)
            own = _drop_samples(success[t, first], success[t, second], idx)
            ref_drop = success[reference, first].mean() - success[reference, second].mean()
            own_drop = success[t, first].mean() - success[t, second].mean()
            bounded = bool(np.all(np.sign(ref) == np.sign(ref_drop)) and ref_drop != 0)
            ratio_ci = _interval(own / ref) if bounded else (None, None)
            ratios.append({"task": t, "reference": reference, "first": first, "second": second,
                           "drop": own_drop, "reference_drop": ref_drop,
                           "difference": own_drop - ref_drop, "difference_ci95": _interval(own - ref),
                           "ratio": own_drop / ref_drop if ref_drop else None, "ratio_ci95": ratio_ci})
    return TaskSweep(tuple(folders), setup, reference, tuple(tasks), tuple(estimators), len(shared),
                     pd.DataFrame(table), steps, pd.DataFrame(ratios))


def _pct(x, signed: bool = False) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{100 * x:+.1f}" if signed else f"{100 * x:.1f}"


def _ratio(x) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.2f}"


def markdown(sweep: TaskSweep) -> str:
    """``tasks.md``: success per task and estimator, each task's drops, the drops against the reference."""
    setup = "; ".join(f"{name.replace('_', ' ')} {v}" for name, v in sweep.setup.items())
    lines = ["# Success across tasks", "",
             f"Folders: {', '.join(sweep.folders)}. {len(sweep.estimators)} estimators x {len(sweep.tasks)} tasks on "
             f"the {sweep.episodes} episodes every one of them ran. Setup: {setup}.", "",
             "| estimator | " + " | ".join(sweep.tasks) + " |", "|---|" + "---:|" * len(sweep.tasks)]
    rate = {(r["task"], r["estimator"]): r for r in sweep.table.to_dict("records")}
    for e in sweep.estimators:
        lines.append(f"| {e} | " + " | ".join(
            f"{_pct(rate[t, e]['success_rate'])} [{_pct(rate[t, e]['ci95_lo'])}, {_pct(rate[t, e]['ci95_hi'])}]"
            for t in sweep.tasks) + " |")
    lines += ["", "(success [%] with its 95 % Wilson interval)", "", "## Drops between neighbouring estimators", "",
              "| task | from | to | drop [points] | 95 % interval (paired) | task monotone (no significant rise) |",
              "|---|---|---|---:|---|---|"]
    for r in sweep.steps.to_dict("records"):
        lines.append(f"| {r['task']} | {r['first']} | {r['second']} | {_pct(r['drop'], True)} | "
                     f"[{_pct(r['ci95_lo'], True)}, {_pct(r['ci95_hi'], True)}] | "
                     f"{'yes' if r['monotone_task'] else 'no'} |")
    if len(sweep.ratios):
        lines += ["", f"## Against {sweep.reference}", "",
                  f"| task | from | to | drop | {sweep.reference}'s drop | difference [points] | 95 % interval | "
                  "ratio | 95 % interval |", "|---|---|---|---:|---:|---:|---|---:|---|"]
        for r in sweep.ratios.to_dict("records"):
            (dlo, dhi), (rlo, rhi) = r["difference_ci95"], r["ratio_ci95"]
            ratio_ci = f"[{_ratio(rlo)}, {_ratio(rhi)}]" if rlo is not None else "unbounded"
            lines.append(f"| {r['task']} | {r['first']} | {r['second']} | {_pct(r['drop'], True)} | "
                         f"{_pct(r['reference_drop'], True)} | {_pct(r['difference'], True)} | "
                         f"[{_pct(dlo, True)}, {_pct(dhi, True)}] | {_ratio(r['ratio'])} | {ratio_ci} |")
        lines += ["", f"(percentile intervals from resampling the shared episodes, the same resample for both tasks; "
                      f"a ratio is unbounded where a resample's {sweep.reference} drop is 0 or turns sign)"]
    return "\n".join(lines + [""])


def write_task_sweep(sweep: TaskSweep, out: str | os.PathLike) -> list[Path]:
    """``sweep`` written into ``out``: :data:`FILES`, all or none. Returns the paths written."""
    ratios = sweep.ratios.copy()
    for name in ("difference_ci95", "ratio_ci95"):
        if name in ratios:
            ratios[name + "_lo"] = [v[0] for v in ratios[name]]
            ratios[name + "_hi"] = [v[1] for v in ratios[name]]
            ratios = ratios.drop(columns=name)
    files = {"tasks.md": markdown(sweep).encode(), "tasks.csv": sweep.table.to_csv(index=False).encode(),
             "steps.csv": sweep.steps.to_csv(index=False).encode(), "ratios.csv": ratios.to_csv(index=False).encode()}
    return write_all(Path(out), files)


__all__ = ["FILES", "TaskSweep", "TaskSweepError", "markdown", "task_of", "task_sweep", "write_task_sweep"]
