"""A leaderboard of grasp success across benchmark folders (``t6d bench leaderboard DIR [DIR ...]``):
every estimator found in the folders, ranked by its success on the episodes they all share, with
the pose metrics beside it, and every pair's paired success difference.

**Episodes.** A record's key is ``EpisodeSpec.key``: ``label|scene|seed`` and the fragments of the
task, loop, motion and sensor noise. Its *episode* is the key without the estimator's parts (the
label in front, and a closed loop's ``|latency=...ms``, the estimator's own measured latency), so
the same scene, seed and scenario run by two estimators is one episode, whichever run or folder
ran it. The leaderboard uses the episodes every estimator ran (the *shared* ones): a success rate
on other scenes would not compare. A clearing run's later attempts start from the pile the
estimator's own earlier picks left, so only its first attempts are episodes here. An estimator
found in two folders is the union of its records there; the same episode's records must agree
(but for the timings, ``benchmark.grid.TIMING_FIELDS``), else the folders hold two different
estimators under one label, refused.

**Setup.** Keys carry the scene, task, loop, motion and sensor noise only when not at their
default, and never the robot, the gripper or the object models, so two folders are compared on
the records' setup fields (:data:`SETUP_FIELDS`) and on their models (per BOP id the object's
name, symmetry flag and diameter; a run keeps no path of its models folder, and ``summary.json``
repeats only the robot and gripper). A field counts as setup where it is constant in each folder:
one that varies inside a folder (a folder resumed with another ``--loop``) is per episode, and the
episodes sort that out. Folders whose setups differ are refused in one line naming the first
difference (:class:`LeaderboardError`).

**Per estimator** (on the shared episodes): episodes, success with its 95 % Wilson interval
(``benchmark.stats.wilson_interval``), the AUC of ADD(-S) and of ADD-S as ``benchmark.study.rank``
computes them (``t6d.metrics.vocap_auc`` up to 0.1 m, no pose a miss), and BOP19's average recalls
(:func:`bop_average_recalls`, "-" until the records carry BOP's errors). Ranked by success (ties
share a rank; AUC of ADD(-S), then the label, order them). **Per pair** (the better ranked first):
the success difference with Newcombe's paired 95 % interval (``benchmark.stats.paired_difference``:
both ran the same scenes, so their outcomes are paired) and the exact McNemar p-value
(``benchmark.stats.mcnemar_exact``). Rates, AUCs, recalls and differences are fractions in [0, 1]
(the Markdown prints them in %).
"""

from __future__ import annotations

import io
import math
import os
import re
import tempfile
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.bop_scores import AR_COLUMNS, ar_arrays, average_recalls
from benchmark.grid import TIMING_FIELDS
from benchmark.record import RecordError
from benchmark.results import column, load, rows
from benchmark.stats import mcnemar_exact, number_or_dash, paired_difference, wilson_interval, wilson_yerr
from envs.robots.gripper import ROBOT_WORDS
from sim.units import m_to_mm
from t6d.metrics import vocap_auc

# Record fields that describe how a run was set up (its command line), not an episode: compared
# across folders. The estimator's own fields (label, kind, noise sigmas, latency) are not setup.
SETUP_FIELDS = ("robot", "gripper", "depth_noise", "rgb_noise", "scene", "task", "grasp_policy", "loop", "camera",
                "wrist_image", "replan_hz", "filter", "motion", "max_attempts")
# what a setup value is called in a message: the robot by its --robot word
_SHOWN = {"robot": {v: k for k, v in ROBOT_WORDS.items()}}
# the estimator's parts of a key after its label: a closed loop's measured latency (EpisodeSpec.key)
_ESTIMATOR_FRAGMENT = re.compile(r"\|latency=[^|]*")
FILES = ("leaderboard.md", "leaderboard.csv", "pairs.csv", "leaderboard.png")

# BOP19's average recall (Hodan et al., "BOP Challenge 2020", ECCV workshops; bop_toolkit): each part's
# recall averaged over its thresholds, AR their mean. MSSD: 0.05..0.5 of the object's diameter;
# MSPD: 5..50 px times the image width / 640 (the benchmark's camera is 640 px wide: 1); VSD:
# misalignment tolerances tau = 0.05..0.5 of the diameter x correctness thresholds 0.05..0.5.


class LeaderboardError(ValueError):
    """Folders that make no leaderboard (no records, one estimator, no shared episode, differing
    setups, one label with two different records): its one line."""


@dataclass(frozen=True)
class Leaderboard:
    """``table``: one row per estimator, ranked (:func:`estimator_row`'s columns); ``pairs``: one row
    per pair (:func:`pair_row`'s); ``setup``: the setup fields all folders share, as shown;
    ``episodes``: shared episodes; ``left_out``: episodes some estimator did not run."""

    folders: tuple[str, ...]
    setup: dict[str, str]
    episodes: int
    left_out: int
    table: pd.DataFrame
    pairs: pd.DataFrame


def bop_average_recalls(g: pd.DataFrame) -> dict[str, float | None]:
    """BOP19's ``ar``, ``ar_vsd``, ``ar_mssd``, ``ar_mspd`` of a group's records, in [0, 1]
    (``benchmark.bop_scores.average_recalls`` over the instances BOP scores); all None for records
    that carry no BOP errors (shown "-")."""
    return average_recalls(ar_arrays(g))


def estimator_row(label: str, g: pd.DataFrame, folders: list[str]) -> dict:
    """One estimator on the shared episodes ``g``: ``episodes``, ``successes``, ``success_rate`` with
    its 95 % Wilson interval (``ci95_lo``, ``ci95_hi``), ``auc_add_s`` (ADD(-S)), ``auc_adds``
    (ADD-S), the BOP recalls (:func:`bop_average_recalls`), and the ``folders`` it came from."""
    n, k = len(g), int(g["success"].sum())
    lo, hi = wilson_interval(k, n)
    return {"estimator": label, "episodes": n, "successes": k, "success_rate": k / n, "ci95_lo": lo, "ci95_hi": hi,
            "auc_add_s": vocap_auc(np.asarray(column(g, "add_s"), dtype=float)),  # no pose: NaN, a miss
            "auc_adds": vocap_auc(np.asarray(column(g, "adds"), dtype=float)),
            **bop_average_recalls(g), "folders": ", ".join(folders)}


def pair_row(first: str, second: str, a: np.ndarray, b: np.ndarray) -> dict:
    """Two estimators' successes ``a``, ``b`` on the same episodes (bool, paired by position):
    ``difference`` = rate of ``first`` - rate of ``second`` with its paired 95 % interval, the
    discordant pairs and the exact McNemar ``p_mcnemar``."""
    d = paired_difference(a, b)
    return {"first": first, "second": second, "episodes": d["episodes"], "difference": d["difference"],
            "ci95_lo": d["ci95"][0], "ci95_hi": d["ci95"][1], "only_first": d["only_first"],
            "only_second": d["only_second"], "p_mcnemar": mcnemar_exact(d["only_first"], d["only_second"])}


def folder_records(folder: str) -> pd.DataFrame:
    """A folder's records (``benchmark.results.load``) with their episode and folder; a clearing run's
    first attempts only."""
    if not Path(folder).is_dir():
        raise LeaderboardError(f"{folder}: not a folder")
    try:
        df = load(folder)
    except (RecordError, KeyError) as e:
        raise LeaderboardError(f"{folder}: {e}") from None
    if not len(df):
        raise LeaderboardError(f"{folder}: no records (records.jsonl of a t6d bench run)")
    df = df[[a in (None, 0) for a in column(df, "attempt")]].copy()
    episodes = []
    for key, label in zip(df["key"], df["estimator"]):
        if not key.startswith(label + "|"):
            raise LeaderboardError(f"{folder}: record {key!r} does not start with its estimator label {label!r}")
        episodes.append(_ESTIMATOR_FRAGMENT.sub("", key[len(label) + 1:]))
    df["episode"], df["folder"] = episodes, folder
    return df


def _setup(df: pd.DataFrame, fields=SETUP_FIELDS) -> dict:
    """The setup ``fields`` constant in a folder's records -> their value."""
    out = {}
    for name in fields:
        values = set(column(df, name))
        if len(values) == 1:
            out[name] = values.pop()
    return out


def _models(df: pd.DataFrame) -> dict[int, tuple]:
    """BOP id -> (name, symmetric, diameter [m] or None) of the objects of a folder's records."""
    first = df.drop_duplicates("obj_id")
    return {int(o): (n, bool(s), d) for o, n, s, d in zip(first["obj_id"], first["object"], first["symmetric"],
                                                       column(first, "diameter"))}


def _shown(name: str, value) -> str:
    return str(_SHOWN.get(name, {}).get(value, value))


def _symmetric(flag: bool) -> str:
    return "symmetric" if flag else "not symmetric"


def _models_difference(a: dict, b: dict) -> str | None:
    """The first object (by BOP id) both folders have whose model differs, in words; None."""
    for obj_id in sorted(set(a) & set(b)):
        (na, sa, da), (nb, sb, db) = a[obj_id], b[obj_id]
        if na != nb:
            return f"object {obj_id} is {na} vs {nb}"
        if sa != sb:
            return f"object {obj_id} is {_symmetric(sa)} vs {_symmetric(sb)}"
        if da is not None and db is not None and not math.isclose(da, db, rel_tol=1e-6):
            return f"object {obj_id}'s diameter is {float(m_to_mm(da)):.1f} vs {float(m_to_mm(db)):.1f} mm"
    return None


def check_setups(frames: dict[str, pd.DataFrame], fields=SETUP_FIELDS) -> dict[str, str]:
    """Refuse folders whose setups (``fields``) differ (:class:`LeaderboardError`, naming the two
    folders and the first difference); the setup they share, as shown."""
    setups = {f: _setup(df, fields) for f, df in frames.items()}
    models = {f: _models(df) for f, df in frames.items()}
    for fa, fb in combinations(frames, 2):
        for name in fields:
            if name in setups[fa] and name in setups[fb] and setups[fa][name] != setups[fb][name]:
                raise LeaderboardError(f"{fa} and {fb} differ in {name}: {_shown(name, setups[fa][name])} vs "
                                       f"{_shown(name, setups[fb][name])}")
        difference = _models_difference(models[fa], models[fb])
        if difference:
            raise LeaderboardError(f"{fa} and {fb} differ in models: {difference}")
    first = setups[next(iter(frames))]
    return {name: _shown(name, v) for name, v in first.items()
            if v is not None and all(s.get(name) == v for s in setups.values())}


def merged_records(df: pd.DataFrame) -> pd.DataFrame:
    """All folders' records (``df``), each key once; a key whose records differ (timings aside) is
    refused, and so is an estimator's episode under two keys."""
    twice = df[df.duplicated("key", keep=False)]
    for key, g in twice.groupby("key", sort=True):
        recs = [{k: v for k, v in r.items() if k not in TIMING_FIELDS and k != "folder"} for r in rows(g)]
        for other, folder in zip(recs[1:], list(g["folder"])[1:]):
            if other != recs[0]:
                fields = sorted(k for k in recs[0].keys() | other.keys() if recs[0].get(k) != other.get(k))
                raise LeaderboardError(f"estimator {recs[0]['estimator']!r}: {g['folder'].iloc[0]} and {folder} "
                                       f"hold different records of episode {recs[0]['episode']!r} "
                                       f"({', '.join(fields[:5])})")
    df = df.drop_duplicates("key", keep="first")
    again = df[df.duplicated(["estimator", "episode"], keep=False)]
    if len(again):
        r = again.iloc[0]
        keys = list(again[(again["estimator"] == r["estimator"]) & (again["episode"] == r["episode"])]["key"])
        raise LeaderboardError(f"estimator {r['estimator']!r} ran episode {r['episode']!r} twice, at two latencies "
                               f"({' and '.join(keys)}): give both runs the same --latency-ms")
    return df


def leaderboard(folders: list[str]) -> Leaderboard:
    """The leaderboard of the records in ``folders`` (module docstring); :class:`LeaderboardError`
    for folders that make none."""
    folders = list(dict.fromkeys(str(f) for f in folders))
    frames = {f: folder_records(f) for f in folders}
    setup = check_setups(frames)
    held = pd.concat(list(frames.values()), ignore_index=True)
    held_in = {label: list(dict.fromkeys(g["folder"])) for label, g in held.groupby("estimator", sort=False)}
    df = merged_records(held)
    labels = list(dict.fromkeys(df["estimator"]))
    if len(labels) < 2:
        raise LeaderboardError(f"only one estimator ({labels[0]}) in {', '.join(folders)}: a leaderboard "
                               "compares two or more")
    ran = {label: set(g["episode"]) for label, g in df.groupby("estimator", sort=False)}
    shared = sorted(set.intersection(*ran.values()))
    if not shared:
        raise LeaderboardError("no episode was run by every estimator (" + ", ".join(
            f"{label}: {len(e)}" for label, e in ran.items()) + " episodes): run them on the same objects and seeds")
    df = df[df["episode"].isin(set(shared))]
    groups = {label: g.set_index("episode").loc[shared] for label, g in df.groupby("estimator", sort=False)}
    table = pd.DataFrame([estimator_row(label, g, held_in[label]) for label, g in groups.items()])
    table = table.sort_values(["success_rate", "auc_add_s", "estimator"], ascending=[False, False, True],
                              ignore_index=True)
    table.insert(0, "rank", [1 + int((table["success_rate"] > r).sum()) for r in table["success_rate"]])
    order = list(table["estimator"])
    success = {label: groups[label]["success"].to_numpy(dtype=bool) for label in order}
    pairs = pd.DataFrame([pair_row(a, b, success[a], success[b]) for a, b in combinations(order, 2)])
    union = set().union(*ran.values())
    return Leaderboard(tuple(folders), setup, len(shared), len(union) - len(shared), table, pairs)


def _pct(x) -> str:
    return number_or_dash(None if x is None or (isinstance(x, float) and math.isnan(x)) else 100 * x, "{:.1f}")


def markdown(board: Leaderboard) -> str:
    """``leaderboard.md``: the ranked estimators, then every pair."""
    setup = "; ".join(f"{name.replace('_', ' ')} {v}" for name, v in board.setup.items())
    lines = ["# Leaderboard: grasp success", "",
             f"Folders: {', '.join(board.folders)}. {len(board.table)} estimators on the {board.episodes} episodes "
             f"every one of them ran" + (f" ({board.left_out} others left out)" if board.left_out else "") + ".", "",
             f"Setup: {setup}.", "",
             "| rank | estimator | episodes | success [%] | 95 % interval | AUC ADD(-S) [%] | AUC ADD-S [%] | AR [%] | "
             "AR VSD | AR MSSD | AR MSPD | folders |", "|---:|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---|"]
    for r in board.table.to_dict("records"):
        lines.append(f"| {r['rank']} | {r['estimator']} | {r['episodes']} | **{_pct(r['success_rate'])}** | "
                     f"[{_pct(r['ci95_lo'])}, {_pct(r['ci95_hi'])}] | {_pct(r['auc_add_s'])} | {_pct(r['auc_adds'])} | "
                     + " | ".join(_pct(r[c]) for c in AR_COLUMNS) + f" | {r['folders']} |")
    lines += ["", "(success: the grasp the estimate drove succeeded, with its 95 % Wilson interval; AUC of the "
                  "accuracy-threshold curve up to 10 cm, no pose a miss; AR: BOP19's average recall, the mean of "
                  "VSD, MSSD and MSPD, '-' where the records carry no BOP errors)", "",
              "## Pairs: success difference on the shared episodes", "",
              "| first | second | episodes | difference [points] | 95 % interval (paired) | only first / only second | "
              "McNemar p (exact) |", "|---|---|---:|---:|---|---:|---:|"]
    for p in board.pairs.to_dict("records"):
        lines.append(f"| {p['first']} | {p['second']} | {p['episodes']} | {100 * p['difference']:+.1f} | "
                     f"[{100 * p['ci95_lo']:+.1f}, {100 * p['ci95_hi']:+.1f}] | {p['only_first']} / {p['only_second']} "
                     f"| {p['p_mcnemar']:.3g} |")
    lines += ["", "(Newcombe's hybrid score interval for paired proportions, method 10; the exact McNemar test: a "
                  "two-sided binomial test of the discordant episodes, those only one of the two succeeded on. An "
                  "interval that excludes 0 tells the two apart on these episodes.)", ""]
    return "\n".join(lines)


def plot(board: Leaderboard) -> bytes:
    """``leaderboard.png`` (its bytes): success with its 95 % interval per estimator, best on top, and
    the AUC of ADD(-S) and of ADD-S beside it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = board.table
    y = np.arange(len(t))[::-1]
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 1.2 + 0.45 * len(t)), sharey=True,
                                  gridspec_kw={"width_ratios": [3, 2]})
    rates = list(t["success_rate"])
    ax.errorbar(rates, y, xerr=wilson_yerr(rates, list(zip(t["ci95_lo"], t["ci95_hi"]))), fmt="o", capsize=3)
    ax.set_yticks(y, list(t["estimator"]), fontsize=8)
    ax.set_xlim(0, 1.02)
    ax.set_xlabel("grasp success rate (95 % Wilson interval)")
    ax.set_title(f"Success on {board.episodes} shared episodes")
    ax2.scatter(t["auc_add_s"], y, marker="s", label="AUC ADD(-S)")
    ax2.scatter(t["auc_adds"], y, marker="^", label="AUC ADD-S")
    ax2.set_xlim(0, 1.02)
    ax2.set_title("Pose accuracy")
    ax2.set_xlabel("AUC (accuracy-threshold curve up to 10 cm)")
    ax2.legend(fontsize=7, loc="lower left")
    for a in (ax, ax2):
        a.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def write_all(out: Path, files: dict[str, bytes]) -> list[Path]:
    """Write every file into ``out`` through temporary files, renamed into place only once all are
    written: an error leaves no half-written output (nor a mix of old and new files)."""
    out.mkdir(parents=True, exist_ok=True)
    written: list[tuple[str, Path]] = []
    try:
        for name, data in files.items():
            fd, tmp = tempfile.mkstemp(dir=out, prefix=f".{name}.", suffix=".tmp")
            written.append((tmp, out / name))
            with os.fdopen(fd, "wb") as f:
                f.write(data)
    except BaseException:
        for tmp, _ in written:
            Path(tmp).unlink(missing_ok=True)
        raise
    for tmp, final in written:
        os.replace(tmp, final)
    return [final for _, final in written]


def write_leaderboard(board: Leaderboard, out: str | os.PathLike) -> list[Path]:
    """``board`` (:func:`leaderboard`) written into ``out``: :data:`FILES` (Markdown, the two CSVs by
    pandas, the plot), all or none. Returns the paths written."""
    files = {"leaderboard.md": markdown(board).encode(), "leaderboard.csv": board.table.to_csv(index=False).encode(),
             "pairs.csv": board.pairs.to_csv(index=False).encode(), "leaderboard.png": plot(board)}
    return write_all(Path(out), files)


__all__ = ["Leaderboard", "LeaderboardError", "SETUP_FIELDS", "bop_average_recalls", "check_setups", "folder_records",
           "leaderboard", "markdown", "merged_records", "write_all", "write_leaderboard"]
