"""``report.html`` beside ``report.md``: one self-contained page a browser opens without network access.

- the report's text and tables: ``report.md`` rendered by markdown-it-py (CommonMark with its table
  rule; the one Markdown grammar, the one the report is written in, so the two pages cannot drift);
- the run's plots (``*.png``) embedded as data URIs;
- interactive plots with plotly (its JavaScript embedded once, so the page needs no network): grasp
  success against the translation error, one point per episode, hover naming the episode (key,
  object, outcome, detail) -- jittered around 0 (failed) and 1 (succeeded), one trace per estimator;
  a placing run's success against the tolerance;
- the failed episodes: key, estimator, object, outcome and detail, the thumbnail of their first frame
  with the true and estimated silhouettes and a link to their recording, when ``t6d bench --record``
  made one (``benchmark.recording``).

plotly, because it writes each figure as an HTML fragment with its library embedded once
(``include_plotlyjs``), its hover templates carry any text per point, and the page stays interactive
offline (bokeh would do the same; matplotlib's figures are the PNGs already embedded).
"""

from __future__ import annotations

import base64
import html
import os
from pathlib import Path

import numpy as np

FILE = "report.html"
STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1200px; color: #222; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 3px 7px; }
th { background: #f2f2f2; }
code { background: #f5f5f5; padding: 0 3px; }
img.plot { max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0; }
img.thumb { width: 240px; }
section { margin-top: 2em; }
"""


def _data_uri(path: Path, mime: str = "image/png") -> str:
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _markdown(text: str) -> str:
    from markdown_it import MarkdownIt

    return MarkdownIt("commonmark", {"html": False}).enable("table").render(text)


def _success_vs_error(records: list[dict]):
    """Success (jittered 0 / 1) against the translation error [mm], one trace per estimator; None
    when no episode has an error."""
    import plotly.graph_objects as go

    fig = go.Figure()
    rng = np.random.default_rng(0)  # the jitter only: the page is the same for the same records
    for estimator in dict.fromkeys(r["estimator"] for r in records):
        rows = [r for r in records if r["estimator"] == estimator and r.get("trans_err_mm") is not None
                and np.isfinite(r["trans_err_mm"])]
        if not rows:
            continue
        y = np.array([1.0 if r.get("success") else 0.0 for r in rows]) + rng.uniform(-0.08, 0.08, len(rows))
        text = [f"{html.escape(r['key'])}<br>{html.escape(r.get('object', ''))}: {html.escape(r.get('outcome', ''))}"
                f"<br>{html.escape((r.get('detail') or '')[:120])}" for r in rows]
        fig.add_trace(go.Scatter(x=[r["trans_err_mm"] for r in rows], y=y, mode="markers", name=estimator,
                                 text=text, hovertemplate="%{text}<br>translation error %{x:.1f} mm<extra></extra>"))
    if not fig.data:
        return None
    fig.update_layout(title="Success against the translation error (one point per episode)",
                      xaxis_title="translation error [mm]", yaxis=dict(title="success", tickvals=[0, 1],
                                                                        ticktext=["failed", "succeeded"]),
                      height=450)
    return fig


def _place_tolerance(records: list[dict]):
    """A placing run's success [%] against the tolerance (mm and deg alike), one line per estimator."""
    import plotly.graph_objects as go

    placed = [r for r in records if r.get("place_within_10mm_10deg") is not None]
    if not placed:
        return None
    fig = go.Figure()
    for estimator in dict.fromkeys(r["estimator"] for r in placed):
        rows = [r for r in placed if r["estimator"] == estimator]
        tol = np.linspace(0, 30, 61)
        ok = [100.0 * np.mean([r.get("outcome") in ("placed", "inserted") and r.get("place_pos_err_mm") is not None
                               and r["place_pos_err_mm"] <= t and r["place_yaw_err_deg"] <= t and r["place_tilt_deg"] <= t
                               for r in rows]) for t in tol]
        fig.add_trace(go.Scatter(x=tol, y=ok, mode="lines", name=estimator,
                                 hovertemplate="%{x:.1f} mm / deg: %{y:.1f} %<extra></extra>"))
    fig.update_layout(title="Placing: success against the tolerance", xaxis_title="tolerance [mm and deg]",
                      yaxis_title="success [%]", height=400)
    return fig


def _failures(records: list[dict], out: Path) -> str:
    from benchmark.recording import recording_path

    failed = [r for r in records if not r.get("success")]
    if not failed:
        return "<p>No episode failed.</p>"
    rows = []
    for r in failed:
        rrd = recording_path(out / "recordings", r["key"])
        thumb = rrd.with_suffix(".png")
        picture = f'<img class="thumb" alt="first frame" src="{_data_uri(thumb)}">' if thumb.is_file() else ""
        link = (f'<a href="{html.escape(os.path.relpath(rrd, out))}">recording</a>' if rrd.is_file() else "")
        rows.append("<tr>" + "".join(f"<td>{c}</td>" for c in (
            f"<code>{html.escape(r['key'])}</code>", html.escape(r.get("estimator", "")), html.escape(r.get("object", "")),
            html.escape(r.get("outcome", "")), html.escape(r.get("detail") or ""), picture, link)) + "</tr>")
    head = "".join(f"<th>{h}</th>" for h in ("key", "estimator", "object", "outcome", "detail", "first frame", ""))
    return (f'<table id="failures"><thead><tr>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table>'
            "<p>Green: the true silhouette; orange: the first estimate's. A recording opens with <code>rerun FILE</code>.</p>")


def write_report_html(markdown_text: str, records: list[dict], out: str | os.PathLike) -> Path:
    """Write ``out/report.html`` (atomically) from the report's Markdown, the run's records and plots."""
    import plotly.io as pio

    out = Path(out)
    parts = [f"<section id='report'>{_markdown(markdown_text)}</section>"]
    figures = [f for f in (_success_vs_error(records), _place_tolerance(records)) if f is not None]
    if figures:
        divs = [pio.to_html(f, include_plotlyjs=(i == 0), full_html=False, div_id=f"plot{i}")
                for i, f in enumerate(figures)]
        parts.append("<section id='interactive'><h2>Interactive plots</h2>" + "".join(divs) + "</section>")
    pngs = sorted(out.glob("*.png"))
    if pngs:
        parts.append("<section id='plots'><h2>Plots</h2>" + "".join(
            f'<figure><img class="plot" alt="{p.name}" src="{_data_uri(p)}"><figcaption>{p.name}</figcaption></figure>'
            for p in pngs) + "</section>")
    parts.append(f"<section><h2>Failed episodes</h2>{_failures(records, out)}</section>")
    page = ("<!doctype html><html lang='en'><head><meta charset='utf-8'><title>t6d bench report</title>"
            f"<style>{STYLE}</style></head><body>{''.join(parts)}</body></html>")
    path = out / FILE
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(path)
    return path
