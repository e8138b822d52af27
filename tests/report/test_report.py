"""`detta report`: one self-contained HTML page per run (nothing fetched from anywhere), and in real headless
Chromium its plots are drawn."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.viz.conftest import write_recording, write_results

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("report")
    results = write_results(write_recording(folder / "small.mcap"), folder / "results.mcap")
    out = folder / "report.html"
    done = subprocess.run([sys.executable, "-m", "detta_studio", "report", str(results), "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return out


def test_the_page_is_self_contained(report):
    page = report.read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page)  # no external resource
    assert "import " not in page.split('<script type="module">', 1)[1]  # the plotting module is inlined
    assert page.count('src="data:image/jpeg;base64,') == 6  # frame thumbnails with the overlays
    assert '"tracks": {"1"' in page  # the run's figures are inside


def test_a_file_that_is_not_a_results_file_is_one_line_of_error(tmp_path):
    recording = write_recording(tmp_path / "plain.mcap", frames=3, depth=False)
    done = subprocess.run([sys.executable, "-m", "detta_studio", "report", str(recording), "--out", str(tmp_path / "r.html")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "not a results file" in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r.html").exists()


@pytest.mark.browser
def test_the_plots_are_drawn_in_chromium(report, tmp_path):
    if not shutil.which(CHROMIUM):
        pytest.skip(f"{CHROMIUM} is missing (apt-get install -y chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(str(tmp_path / "profile"), executable_path=CHROMIUM,
                                                                args=FLAGS, headless=True)
        requested = []
        context.route("**/*", lambda route: (requested.append(route.request.url), route.continue_() if
                                             route.request.url.startswith(("file:", "data:")) else route.abort()))
        page = context.new_page()
        errors = []
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(report.as_uri())
        page.locator("svg.plot").first.wait_for(timeout=30_000)
        assert not errors
        assert page.locator(".track-plots").count() == 2
        drawn = page.eval_on_selector_all("path.series", "paths => paths.filter(p => p.getAttribute('d').length > 20).length")
        assert drawn >= 6  # filtered and ground-truth yaw, joint offsets, per track
        assert page.locator(".markers circle").count() > 20  # raw observations
        assert page.locator(".histograms rect.bar").count() > 5
        assert page.locator(".timing, .quality table").count() >= 1
        context.close()
    assert all(url.startswith(("file:", "data:")) for url in requested)


@pytest.mark.browser
def test_a_real_time_runs_figures_are_shown(tmp_path):
    """Stats with a ``realtime`` block (what `detta run --realtime` stores) get a "Real time" section: rates, budget,
    latency, drops and the deadline scheduler's per-module figures."""
    if not shutil.which(CHROMIUM):
        pytest.skip(f"{CHROMIUM} is missing (apt-get install -y chromium)")
    import json

    from playwright.sync_api import sync_playwright

    results = write_results(write_recording(tmp_path / "small.mcap"), tmp_path / "results.mcap")
    stage = {"seconds": 0.1, "ms_per_frame": 5.0, "hz": 200.0}
    stats = {"frames": 20, "seconds": 2.0, "hz": 10.0, "analysis_stage_hz": 50.0,
             "stages": {name: stage for name in ("read", "detect", "track", "head", "skeleton", "filter", "sinks")},
             "realtime": {"target_hz": 10.0, "achieved_hz": 9.9, "budget_ms": 100.0, "dropped_frames": 3,
                          "over_budget_frames": 2, "stopped_by": "end of source",
                          "latency_ms": {"p50": 21.5, "p95": 40.25, "max": 77.0},
                          "scheduler": {"head": {"effective_stride": 1.0, "share": 1.0, "locked_share": 0.9},
                                        "skeleton": {"effective_stride": 4.5, "share": 0.22, "locked_share": 0.9}}}}
    (tmp_path / "stats.json").write_text(json.dumps(stats))
    out = tmp_path / "report.html"
    done = subprocess.run([sys.executable, "-m", "detta_studio", "report", str(results), "--out", str(out),
                           "--stats", str(tmp_path / "stats.json")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(str(tmp_path / "profile"), executable_path=CHROMIUM,
                                                                args=FLAGS, headless=True)
        context.route("**/*", lambda route: route.continue_() if route.request.url.startswith(("file:", "data:")) else route.abort())
        page = context.new_page()
        page.goto(out.as_uri())
        section = page.locator("section.realtime")
        section.wait_for(timeout=30_000)
        text = section.inner_text()
        assert "budget 100 ms" in text and "p95 40.3" in text and "frames dropped: 3, over budget: 2" in text
        rows = section.locator("tbody tr")
        assert rows.count() == 2 and rows.nth(1).inner_text().split() == ["skeleton", "4.5", "22", "90"]
        context.close()
