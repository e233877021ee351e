"""The report's closed-loop parts: open and closed loop side by side per estimator and target
motion, and success against the target's speed for each estimator (``success_vs_speed.png``).

A record's *condition* is how its attempt used the estimator: ``open`` or ``closed <camera>``
(``+cv`` with the filter; the replan rate when it is not the default), and the target's motion.
Records written before closed loops existed are open-loop, static ones.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from benchmark.scenarios.loops import DEFAULT_REPLAN_HZ
from envs.robots.wrist_camera import DEFAULT_WRIST_IMAGE
from benchmark.results import column, rows, table
from benchmark.stats import median_or_none, number_or_dash, wilson_interval, wilson_yerr


def loop_of(r: dict) -> str:
    """``open`` or ``closed wrist`` / ``closed scene`` (``+cv``, ``@H Hz`` when not the default)."""
    if r.get("loop", "open") != "closed":
        return "open"
    text = f"closed {r.get('camera', 'scene')}"
    if r.get("camera") == "wrist" and r.get("wrist_image", DEFAULT_WRIST_IMAGE) != DEFAULT_WRIST_IMAGE:
        text += f" {r.get('wrist_image') or '640x480'}"  # records before wrist_image: the full size
    if r.get("filter", "none") != "none":
        text += f"+{r['filter']}"
    if r.get("replan_hz") not in (None, DEFAULT_REPLAN_HZ):
        text += f"@{r['replan_hz']:g}Hz"
    return text


def condition_of(r: dict) -> str:
    """The loop and the motion: ``open``, ``closed wrist, slide:0.05`` ..."""
    motion = r.get("motion", "none")
    return loop_of(r) + ("" if motion == "none" else f", {motion}")


def has_loops(records: list[dict]) -> bool:
    return any(condition_of(r) != "open" for r in records)


def labelled_by_loop(records: list[dict]) -> list[dict]:
    """The records with the condition in the estimator label (``oracle [closed wrist, slide:0.05]``;
    the label run under in ``base_estimator``) when the folder holds more than one condition."""
    if len({condition_of(r) for r in records}) < 2:
        return records
    return [{**r, "estimator": f"{r['estimator']} [{condition_of(r)}]",
             "base_estimator": r.get("base_estimator", r["estimator"])} for r in records]


def loops_summary(records: list[dict]) -> dict | None:
    """Per estimator (its own label), motion and loop: episodes, success (95 % Wilson interval),
    median time to grasp [s], mean estimates and re-plans, grasp switches, latency [ms], the
    median translation error of the last pose planned from [mm] and the share of the attempt's
    wall time spent rendering the loop's frames; None when every record is open and static."""
    if not has_loops(records):
        return None
    df = table(records).assign(_base=[r.get("base_estimator", r["estimator"]) for r in records],
                               _loop=[loop_of(r) for r in records], _motion=[r.get("motion", "none") for r in records])
    out = []
    for (base, motion, loop), g in df.groupby(["_base", "_motion", "_loop"], sort=True):
        n, k = len(g), int(g["success"].sum())
        wall = float(np.sum(column(g, "wall_time", 0.0)))
        first = rows(g.iloc[:1])[0]
        out.append({"estimator": base, "motion": motion, "speed": float(first.get("motion_speed") or 0.0),
                    "loop": loop, "episodes": n, "success_rate": k / n, "success_ci95": wilson_interval(k, n),
                    "median_time_to_grasp": median_or_none(column(g, "time_to_grasp")),
                    "mean_estimates": float(np.mean(column(g, "n_estimates", 1))),
                    "mean_replans": float(np.mean(column(g, "n_replans", 0))),
                    "grasp_switches": int(sum(column(g, "grasp_switches", 0))),
                    "latency_ms": median_or_none(column(g, "latency_ms")),
                    "median_last_trans_err_mm": median_or_none(column(g, "last_trans_err_mm")),
                    "render_share": float(np.sum(column(g, "render_time", 0.0)) / wall) if wall else None,
                    "mean_wall_time": wall / n})
    return {"rows": out}


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


def loops_markdown(records: list[dict]) -> list[str]:
    """The report's section on loops and moving targets (none without them)."""
    summary = loops_summary(records)
    if summary is None:
        return []
    lines = ["## Open and closed loop", "",
             "| Estimator | target | loop | success [%] | time to grasp [s] | estimates | re-plans | grasp switches | "
             "latency [ms] | last pose's error [mm] | rendering [% of wall time] |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for row in summary["rows"]:
        lo, hi = row["success_ci95"]
        lines.append(f"| {row['estimator']} | {row['motion']} | {row['loop']} | {_pct(row['success_rate'])} "
                     f"({row['episodes']}) [{_pct(lo)}, {_pct(hi)}] | {number_or_dash(row['median_time_to_grasp'])} | "
                     f"{row['mean_estimates']:.1f} | {row['mean_replans']:.1f} | {row['grasp_switches']} | "
                     f"{number_or_dash(row['latency_ms'], '{:.1f}')} | {number_or_dash(row['median_last_trans_err_mm'], '{:.1f}')} | "
                     f"{_pct(row['render_share'])} |")
    lines += ["", "(episodes in parentheses, 95 % Wilson interval in brackets; time to grasp: sim time from the "
                  "first image to the fingers closed, median; estimates, re-plans: means per attempt; the last "
                  "pose's error: translation of the last pose a grasp was planned from against the true pose then, "
                  "median. `success_vs_speed.png`: success against the target's speed.)", ""]
    return lines


def plot_success_vs_speed(records: list[dict], out) -> list:
    """``success_vs_speed.png``: success against the target's speed (``slide``; a static target is
    speed 0), one panel per estimator, one line per loop."""
    summary = loops_summary(records)
    if summary is None:
        return []
    speeds = [r for r in summary["rows"] if r["motion"] == "none" or r["motion"].startswith("slide")]
    estimators = sorted({r["estimator"] for r in speeds})
    if not estimators:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(estimators), figsize=(4.2 * len(estimators), 3.6), squeeze=False)
    for ax, label in zip(axes[0], estimators):
        for loop, g in pd.DataFrame.from_records([r for r in speeds if r["estimator"] == label]).groupby("loop"):
            rs = g.sort_values("speed", kind="stable").to_dict("records")
            rate = [r["success_rate"] for r in rs]
            ax.errorbar([100 * r["speed"] for r in rs], rate, yerr=wilson_yerr(rate, [r["success_ci95"] for r in rs]),
                        marker="o", capsize=3, label=loop)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("target speed [cm/s]")
        ax.set_ylim(0, 1.05)
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("grasp success rate")
    fig.tight_layout()
    path = out / "success_vs_speed.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]
