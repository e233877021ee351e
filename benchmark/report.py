"""The benchmark's outputs from its records: ``summary.json``, ``report.md``, plots, a terminal table.

Records are ``benchmark.record.EpisodeRecord`` dicts (the fields are documented there); this
module reads them as plain dicts, so records written before a field existed still report. A
record (one grasp attempt) holds at least: ``estimator`` (label), ``obj_id``, ``object``,
``seed``, ``symmetric``, ``add``, ``adds``, ``add_s`` (ADD-S for symmetric objects, else ADD)
[m] (None when the estimator gave no pose), ``rot_err_deg``, ``trans_err_mm``, ``outcome``,
``success``, ``wall_time`` [s]; and ``robot`` and ``gripper`` (``robotiq_2f85 (Menagerie)`` or
``builtin_parallel_jaw``), which the summary (per estimator) and the report repeat. ``trans_ray_mm``
and ``trans_lateral_mm`` (the translation error along / across the camera ray [mm]) feed the
median pose errors where a record has them.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.bop_scores import AR_COLUMNS, ar_arrays, average_recalls
from benchmark.place_report import (insert_markdown, insert_summary, place_markdown, place_summary,
                                    plot_place_tolerance)
from benchmark.results import column, missing, rows, table
from benchmark.loops_report import labelled_by_loop, loops_markdown, loops_summary, plot_success_vs_speed
from benchmark.scenes_report import (labelled_by_obstacles, labelled_by_scene, plot_visibility, scene_kinds, scene_of, scenes_markdown,
                                     scenes_summary)
from benchmark.transfer_report import transfer_markdown
from benchmark.stats import clustered_median_ci, number_or_dash, success_in_bins, wilson_interval, wilson_yerr
from benchmark.study.markdown import study_markdown
from benchmark.study.plots import study_plots
from benchmark.study.summary import study_summary
from envs.outcome import OUTCOMES, PLACE_OUTCOMES, TASK_OUTCOMES
from sim.units import m_to_mm
from t6d.metrics import finite_magnitudes, median_pose_errors, vocap_auc, vocap_curve


def _errors_inf(column) -> list[float]:
    """Errors (a column, or any iterable) with the misses (None / NaN: no pose) as inf, as the AUCs count them."""
    return [math.inf if missing(v) else float(v) for v in column]



def shown_outcomes(summary: dict) -> list[str]:
    """The outcome columns of the report: every outcome; a place's when some attempt placed, the
    fixed grasp policy's when it occurred."""
    seen = {o for s in summary.values() for o in s["outcomes"]}
    return [o for o in OUTCOMES if o not in TASK_OUTCOMES or o in seen
            or (o in PLACE_OUTCOMES and seen & set(PLACE_OUTCOMES))]


def _pose_errors(g: pd.DataFrame) -> dict:
    """``t6d.metrics.median_pose_errors`` of a group's records (a median is None when no record has
    that error: no pose at all, or records written before the field existed)."""
    return median_pose_errors(column(g, "trans_ray_mm"), column(g, "trans_lateral_mm"), column(g, "rot_err_deg"))


def _median_ray_ci95(g: pd.DataFrame) -> tuple[float, float] | None:
    """95 % interval of the median |error along the ray| [mm] of a group's records, their seeds
    resampled (``benchmark.stats.clustered_median_ci``: the episodes of a seed share its viewpoint
    draw), in seed order: the same records give the same interval in whatever order the workers
    wrote them."""
    return clustered_median_ci([finite_magnitudes(column(s, "trans_ray_mm")) for _, s in g.groupby("seed", sort=True)])


def _estimator_order(g: pd.DataFrame):
    """Oracle, then increasing noise (family by family), then learned estimators: by the group's first record."""
    r = {k: (None if missing(v) else v) for k, v in g.iloc[0].items()}
    return (r.get("kind") != "oracle", r.get("kind") == "t6d", r.get("noise_family") or "",
            r.get("trans_sigma_mm") or 0, r.get("rot_sigma_deg") or 0, r.get("noise_level") or 0, r["estimator"])


def summarise(records: list[dict]) -> dict:
    """Per estimator: success rate (with its interval), outcome counts, pose AUCs; per object too --
    group-bys of the records' table (``benchmark.results``)."""
    if not records:
        return {}
    df = table(records)
    summary = {}
    for label, rs in sorted(df.groupby("estimator", sort=False), key=lambda item: _estimator_order(item[1])):
        n, k = len(rs), int(rs["success"].sum())
        per_object = {}
        for (obj_id, name), ors in rs.groupby(["obj_id", "object"], sort=True):
            per_object[name] = {"obj_id": int(obj_id), "episodes": len(ors), "success_rate": int(ors["success"].sum()) / len(ors),
                                "auc_adds": vocap_auc(_errors_inf(ors["adds"])),
                                "auc_add_s": vocap_auc(_errors_inf(ors["add_s"])),
                                "pose_errors": _pose_errors(ors)}
        summary[label] = {
            "robot": _joined(column(rs, "robot", "2f85")), "gripper": _joined(record_gripper(r) for r in rows(rs)),
            "episodes": n, "success_rate": k / n, "success_ci95": wilson_interval(k, n),
            "outcomes": dict(Counter(rs["outcome"])),
            "auc_adds": vocap_auc(_errors_inf(rs["adds"])),
            "auc_add_s": vocap_auc(_errors_inf(rs["add_s"])),
            "bop_ar": average_recalls(ar_arrays(rs)),
            "mean_wall_time": float(np.mean(np.asarray(rs["wall_time"], dtype=float))),
            "median_estimate_time": float(np.median(np.asarray(column(rs, "estimate_time", 0.0), dtype=float))),
            "pose_errors": _pose_errors(rs),
            "median_ray_ci95": _median_ray_ci95(rs),
            "per_object": per_object,
        }
    return summary


def record_gripper(record: dict) -> str:
    """The gripper of a record; records written before the built-in gripper existed had Menagerie's."""
    from envs.robots.gripper import MENAGERIE_LABEL

    return record.get("gripper", MENAGERIE_LABEL)


def _joined(values) -> str:
    """The distinct values, sorted, comma-separated (one, in a folder the runner wrote)."""
    return ", ".join(sorted(set(values)))


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def _object_table(objects, summary: dict, cell, total) -> list[str]:
    """Rows = objects + all, columns = estimators; ``cell(per_object)``, ``total(summary)``."""
    labels = list(summary)
    lines = ["| Object | " + " | ".join(labels) + " |", "|---|" + "---:|" * len(labels)]
    for _, name in objects:
        cells = [cell(summary[l]["per_object"][name]) if name in summary[l]["per_object"] else "-" for l in labels]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append("| **all** | " + " | ".join(total(summary[l]) for l in labels) + " |")
    return lines


def _errors_cell(errors: dict, ray_ci95: tuple[float, float] | None = None) -> str:
    """``ray [lo, hi] / lateral mm, rotation deg`` of ``t6d.metrics.median_pose_errors`` (the
    bracket only with an interval of the median along the ray)."""
    ray, lateral, rot = (number_or_dash(errors[key], "{:.0f}")
                         for key in ("median_ray_mm", "median_lateral_mm", "median_rot_err_deg"))
    interval = f" [{ray_ci95[0]:.0f}, {ray_ci95[1]:.0f}]" if ray_ci95 is not None else ""
    return f"{ray}{interval} / {lateral} mm, {rot} deg"


def _scene_sentence(records: list[dict]) -> str:
    """What the records' scenes were, in one sentence."""
    parts = []
    for kind in scene_kinds(records):
        rs = [r for r in records if scene_of(r) == kind]
        if kind == "single":
            parts.append(f"single (the target alone on the table, {len(rs)} attempts)")
        else:
            sizes = [r.get("n_objects") or 0 for r in rs if r.get("attempt") in (None, 0)]
            what = "clearing a table" if kind == "clear" else "clutter (one pick per pile)"
            parts.append(f"{what}: {len({r['seed'] for r in rs})} piles of {min(sizes, default=0)}-"
                         f"{max(sizes, default=0)} objects, {len(rs)} attempts")
    return "Scenes: " + "; ".join(parts) + "."


def _bop_ar_lines(summary: dict) -> list[str]:
    """BOP's Average Recall per estimator ([] when no record carries BOP's errors)."""
    if all(s["bop_ar"]["ar"] is None for s in summary.values()):
        return []
    lines = ["", "## BOP Average Recall [%]: AR, AR_VSD, AR_MSSD, AR_MSPD", "",
             "| Estimator | AR | AR_VSD | AR_MSSD | AR_MSPD |", "|---|---:|---:|---:|---:|"]
    for label, s in summary.items():
        ar = s["bop_ar"]
        lines.append(f"| {label} | " + " | ".join(_pct(ar[c]) if ar[c] is not None else "-" for c in AR_COLUMNS) + " |")
    lines += ["", "(BOP19's thresholds: VSD tau and theta 0.05 .. 0.5, delta 15 mm; MSSD 0.05 .. 0.5 of the diameter; "
                  "MSPD 5 .. 50 px x width / 640; instances at least 10 % visible; a miss is wrong at every threshold)"]
    return lines


def markdown_report(records: list[dict], summary: dict) -> str:
    objects = sorted({(r["obj_id"], r["object"]) for r in records})
    lines = ["# Pose-to-task benchmark", "",
             f"{len(records)} grasp attempts: {len(summary)} estimators x {len(objects)} objects x "
             f"{len({r['seed'] for r in records})} seeds.", "", _scene_sentence(records), "",
             f"Robot: {_joined(r.get('robot', '2f85') for r in records)}; "
             f"gripper: {_joined(record_gripper(r) for r in records)}; "
             f"depth noise: {_joined(r.get('depth_noise', 'off') for r in records)}; "
             f"RGB noise: {_joined(r.get('rgb_noise', 'off') for r in records)}.", "", "## Grasp success per object [%]", ""]
    lines += _object_table(objects, summary, lambda po: f"{_pct(po['success_rate'])} ({po['episodes']})",
                           lambda s: f"**{_pct(s['success_rate'])}** [{_pct(s['success_ci95'][0])}, "
                                     f"{_pct(s['success_ci95'][1])}]")
    lines += ["", "(episodes in parentheses; 95 % Wilson interval of the overall rate in brackets)", "",
              "## Pose accuracy per object: AUC of ADD-S / AUC of ADD(-S) [%]", ""]
    lines += _object_table(objects, summary, lambda po: f"{_pct(po['auc_adds'])} / {_pct(po['auc_add_s'])}",
                           lambda s: f"{_pct(s['auc_adds'])} / {_pct(s['auc_add_s'])}")
    lines += _bop_ar_lines(summary)
    lines += ["", "## Median pose errors per object: along the ray / across it [mm], rotation [deg]", ""]
    lines += _object_table(objects, summary, lambda po: _errors_cell(po["pose_errors"]),
                           lambda s: f"**{_errors_cell(s['pose_errors'], s.get('median_ray_ci95'))}**")
    lines += ["", "(over the episodes with a pose; along the ray: the magnitude of the translation error along the "
                  "camera ray through the true origin, with the 95 % interval of its overall median in brackets, "
                  "the seeds resampled, since a seed's episodes share its viewpoint draw; rotation: geodesic, not reduced "
                  "by symmetries)"]
    outcomes = shown_outcomes(summary)
    lines += ["", "## Outcomes", "", "| Estimator | " + " | ".join(outcomes) + " |", "|---|" + "---:|" * len(outcomes)]
    for label, s in summary.items():
        lines.append(f"| {label} | " + " | ".join(str(s["outcomes"].get(o, 0)) for o in outcomes) + " |")
    lines += ["", "## Time per estimate", "", "| Estimator | median [ms] |", "|---|---:|"]
    lines += [f"| {label} | {1000 * s['median_estimate_time']:.1f} |" for label, s in summary.items()]
    lines += [""] + scenes_markdown(records) + place_markdown(records, list(summary))
    lines += insert_markdown(records, list(summary))
    lines += loops_markdown(records)
    lines += transfer_markdown(records)
    lines += ["", "## Plots", "", "- `pose_to_task.png`: grasp success vs. ADD(-S) error (binned, 95 % Wilson intervals),",
              "  overall and per object.", "- `accuracy_threshold.png`: ADD and ADD-S accuracy-threshold curves with their AUC.",
              "- `outcomes.png`: outcome breakdown per estimator.", ""]
    return "\n".join(lines)


def terminal_table(summary: dict) -> str:
    grippers = _joined(s.get("gripper", "") for s in summary.values())
    rows = [f"gripper: {grippers}", f"{'estimator':28s} {'episodes':>8s} {'success':>8s} {'AUC ADD-S':>10s} "
                                    f"{'AUC ADD(-S)':>12s} {'estimate ms':>12s} {'ray mm':>7s} {'rot deg':>8s}"]
    for label, s in summary.items():
        ray, rot = (number_or_dash(s["pose_errors"][key], "{:.0f}") for key in ("median_ray_mm", "median_rot_err_deg"))
        rows.append(f"{label:28s} {s['episodes']:8d} {_pct(s['success_rate']):>7s}% "
                    f"{_pct(s['auc_adds']):>9s}% {_pct(s['auc_add_s']):>11s}% {1000 * s['median_estimate_time']:12.1f} "
                    f"{ray:>7s} {rot:>8s}")
    return "\n".join(rows)


BIN_EDGES_M = np.array([0.0, 0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.25, np.inf])


def success_by_error(records: list[dict], edges=BIN_EDGES_M) -> list[dict]:
    """Success rate in ADD(-S) bins [m] with 95 % Wilson intervals; no pose goes in the last bin."""
    return success_in_bins(_errors_inf(r["add_s"] for r in records), [bool(r["success"]) for r in records], edges)


def plot_all(records: list[dict], summary: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    objects = sorted({(r["obj_id"], r["object"]) for r in records})
    panels = [("all objects", records)] + [(name, [r for r in records if r["obj_id"] == i]) for i, name in objects]
    cols = min(4, len(panels))
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False, sharey=True)
    for ax, (title, rs) in zip(axes.flat, panels):
        bins = success_by_error(rs)
        x = np.arange(len(bins))
        rate = [b["rate"] for b in bins]
        ax.bar(x, rate, yerr=wilson_yerr(rate, [b["ci95"] for b in bins]), capsize=3, color="tab:blue", alpha=0.8)
        ax.set_xticks(x, [f"<{float(m_to_mm(b['hi'])):g}" if np.isfinite(b["hi"]) else f">{float(m_to_mm(b['lo'])):g}" for b in bins],
                      rotation=45, fontsize=7)
        ax.set_title(title, fontsize=9)
        ax.set_ylim(0, 1.05)
        ax.set_xlabel("ADD(-S) [mm]", fontsize=8)
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    axes[0, 0].set_ylabel("grasp success rate")
    fig.suptitle("Pose-to-task curve: grasp success vs. pose error (95 % Wilson intervals)")
    fig.tight_layout(rect=(0, 0, 1, 0.97))  # room for the title
    paths.append(out / "pose_to_task.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, metric, title in ((axes[0], "add", "ADD"), (axes[1], "adds", "ADD-S")):
        for label in summary:
            errors = _errors_inf(r[metric] for r in records if r["estimator"] == label)
            mrec, mpre = vocap_curve(errors)
            ax.step(m_to_mm(mrec), mpre, where="pre", label=f"{label} (AUC {100 * vocap_auc(errors):.1f})")
        ax.set_title(f"{title} accuracy-threshold curve")
        ax.set_xlabel("threshold [mm]")
        ax.set_xlim(0, 100)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("accuracy")
    fig.tight_layout()
    paths.append(out / "accuracy_threshold.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(summary)), 4))
    bottom = np.zeros(len(summary))
    for outcome in shown_outcomes(summary):
        frac = np.array([s["outcomes"].get(outcome, 0) / s["episodes"] for s in summary.values()])
        ax.bar(list(summary), frac, bottom=bottom, label=outcome)
        bottom += frac
    ax.set_ylabel("fraction of attempts")
    ax.set_title("Outcomes per estimator")
    ax.legend(fontsize=7, bbox_to_anchor=(1.01, 1), loc="upper left")
    plt.setp(ax.get_xticklabels(), rotation=30, ha="right", fontsize=7)
    fig.tight_layout()
    paths.append(out / "outcomes.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


# The study's analyses (benchmark.study) need this many estimators to rank.
STUDY_MIN_ESTIMATORS = 3


def write_report(records: list[dict], out: str | Path) -> dict:
    """Write summary.json, report.md, report.html (``benchmark.report_html``) and the plots into ``out``;
    returns the per-estimator summary.

    ``summary.json`` is ``{"estimators": {label: summarise(...)[label]}, "study": ...}``: with at
    least :data:`STUDY_MIN_ESTIMATORS` estimators, ``study`` holds ``benchmark.study.summary``'s
    per-object tolerances, logistic fits and rank correlation of the pose metrics with grasp
    success (also appended to report.md, with its plots), else None.

    The records are read in the order of their keys, not of ``records.jsonl`` (the order in which
    parallel workers finished): the fits and bootstraps sum in that order, so a rerun of the
    same grid gives the same summary to the last bit."""
    out = Path(out)
    records = labelled_by_loop(labelled_by_obstacles(labelled_by_scene(sorted(records, key=lambda r: r["key"]))))
    summary = summarise(records)
    study = None
    text = markdown_report(records, summary)
    # the study compares estimators on the same scenes: one scene kind at a time (picks, not clearing runs)
    kinds = [k for k in scene_kinds(records) if k != "clear"]
    study_records = [r for r in records if scene_of(r) == (kinds[0] if kinds else "")]
    if len(kinds) == 1 and len({r["estimator"] for r in study_records}) >= STUDY_MIN_ESTIMATORS:
        study = study_summary(study_records)
        text += "\n" + "\n".join(study_markdown(study)) + "\n"
    plot_all(records, summary, out)
    plot_visibility(records, out)
    plot_success_vs_speed(records, out)
    plot_place_tolerance(records, out, list(summary))
    if study is not None:
        study_plots(study, study_records, out)
    from benchmark.latency import stored_latencies

    latency = stored_latencies(out)  # the run's calibration (benchmark.latency), kept for resumes
    place, insert = place_summary(records, list(summary)), insert_summary(records, list(summary))
    (out / "summary.json").write_text(json.dumps({"estimators": summary, "study": study,
                                                  "scenes": scenes_summary(records), "loops": loops_summary(records),
                                                  **({"place": place} if place else {}),
                                                  **({"insert": insert} if insert else {}),
                                                  **({"latency": latency} if latency else {})},
                                                 indent=2, allow_nan=False))
    (out / "report.md").write_text(text)
    from benchmark.report_html import write_report_html

    write_report_html(text, records, out)
    return summary
