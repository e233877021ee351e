"""report.html: one self-contained page, opened from a small run in a real browser -- Debian's
Chromium, headless, which ``setup.sh --test`` installs -- whose DOM, after its scripts ran, holds the
report's tables (their rows), the estimators' names, the failed episodes with their thumbnails and
recording links, and plotly's rendered plots."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """A run of the oracle and a 10 mm / 10 deg noisy estimator, 1 object x 2 seeds, failures recorded."""
    pytest.importorskip("rerun")
    from bench_cli import run_bench

    tmp = tmp_path_factory.mktemp("report")
    done = run_bench(tmp, "--objects", "4", "--seeds", "2", "--estimator", "oracle,noisy", "--noise", "10,10",
                     "--record", "failures")
    assert done.returncode == 0, done.stderr
    return tmp / "out"


def test_the_page_needs_no_network_and_embeds_its_plots(small_run):
    from html.parser import HTMLParser

    class Sources(HTMLParser):
        def __init__(self):
            super().__init__()
            self.sources = []

        def handle_starttag(self, tag, attrs):
            a = dict(attrs)
            self.sources += [(tag, a[k]) for k in ("src", "href") if k in a and tag in ("script", "link", "img", "iframe")]

    parser = Sources()
    parser.feed((small_run / "report.html").read_text())
    # every script inline, every image a data URI: nothing to fetch at view time
    assert parser.sources and all(v.startswith("data:") for _, v in parser.sources), parser.sources[:3]
    assert sum(tag == "img" for tag, _ in parser.sources) >= 3  # the run's plots and a thumbnail


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium (setup.sh --test installs Debian's)")
def test_report_html_opens_in_headless_chromium_with_its_tables_and_plots(small_run):
    records = [json.loads(line) for line in (small_run / "records.jsonl").read_text().splitlines()]
    dom = subprocess.run([CHROMIUM, "--headless", "--disable-gpu", "--no-sandbox", "--virtual-time-budget=20000",
                          "--dump-dom", (small_run / "report.html").as_uri()],
                         capture_output=True, text=True, timeout=120).stdout
    assert dom.strip().endswith("</html>")
    for estimator in {r["estimator"] for r in records}:
        assert estimator in dom
    # the summary table: a row per estimator
    table = re.search(r"<table>.*?</table>", dom, re.S).group(0)
    assert len(re.findall(r"<tr>", table)) == 1 + len({r["estimator"] for r in records})
    # the failed episodes: one row each, with the thumbnail and the link to its recording
    failures = re.search(r'<table id="failures">.*?</table>', dom, re.S).group(0)
    failed = [r for r in records if not r["success"]]
    assert failed and len(re.findall(r"<tr>", failures)) == 1 + len(failed)
    assert failures.count('class="thumb"') == len(failed) and failures.count(".rrd\">recording</a>") == len(failed)
    # plotly ran: its graph divs hold rendered SVG
    assert "js-plotly-plot" in dom and "main-svg" in dom
