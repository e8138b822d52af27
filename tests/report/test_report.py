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
