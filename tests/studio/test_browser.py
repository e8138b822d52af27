"""The studio end to end in real headless Chromium (Debian's chromium driven by playwright; every request that does
not go to 127.0.0.1 is aborted): list the folder, see a dropped-in recording appear, run the pipeline from the form
with live progress, look at the run's tables and plots, open the run in the annotation tool, open its report,
and cancel a run."""

from __future__ import annotations

import contextlib
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.browser import loopback_context
from tests.viz.conftest import write_recording

pytestmark = pytest.mark.browser



@pytest.fixture()
def browser(tmp_path) -> Iterator:
    """A fresh Chromium context (own profile) whose non-loopback requests are aborted and recorded."""
    with loopback_context(tmp_path / "profile", 1400, 900) as context:
        yield context


@contextlib.contextmanager
def studio(folder: Path) -> Iterator[tuple[subprocess.Popen, str]]:
    """``detta studio FOLDER --port 0`` in the background, with the URL it prints; SIGTERM on exit."""
    process = subprocess.Popen([sys.executable, "-m", "detta_studio", "studio", str(folder), "--port", "0"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        seen = []
        while time.monotonic() < deadline:
            line = process.stdout.readline()
            seen.append(line)
            if match := re.search(r"open (http://127\.0\.0\.1:\d+/)", line):
                break
            if not line and process.poll() is not None:
                raise AssertionError("detta studio ended:\n" + "".join(seen))
        else:
            raise AssertionError("detta studio printed no URL:\n" + "".join(seen))
        yield process, match.group(1)
    finally:
        process.terminate()
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def test_list_run_and_open_results(browser, tmp_path):
    folder = tmp_path / "recordings"
    folder.mkdir()
    write_recording(folder / "small.mcap")
    with studio(folder) as (process, url):
        page = browser.new_page()
        page.goto(url)
        row = page.locator('tr[data-recording="small.mcap"]')
        row.wait_for(timeout=30_000)
        assert row.locator(".frames").inner_text() == "24"
        assert row.locator('.channel.present[data-channel="depth"]').count() == 1
        assert row.locator('.channel.present[data-channel="ground_truth"]').count() == 1
        assert row.locator('.channel.present[data-channel="public_detections"]').count() == 0
        page.wait_for_function("document.querySelector('tr[data-recording=\"small.mcap\"] img').naturalWidth > 0", timeout=30_000)

        write_recording(folder / "dropped.mcap", frames=6, depth=False)  # appears without a restart
        page.locator('tr[data-recording="dropped.mcap"]').wait_for(timeout=30_000)
        assert page.locator('tr[data-recording="dropped.mcap"] .channel.present[data-channel="depth"]').count() == 0

        row.locator(".run-button").click()
        form = page.locator("#run-form")
        form.wait_for()
        assert form.locator("select[name=detector]").input_value() == "depth"  # depth + calibration → depth
        form.locator("select[name=tracker]").select_option("gt")
        form.locator("input[name=stride]").fill("2")
        form.locator("#start-run").click()
        page.locator('#runs tr[data-state="done"]').wait_for(timeout=240_000)
        assert page.locator('#runs tr[data-state="done"] progress').get_attribute("value") == "24"

        details = page.locator("#run-details")
        details.locator(".quality table").first.wait_for(timeout=60_000)
        assert details.locator(".timing table tbody tr").count() == 7  # read … sinks
        assert details.locator(".track-plots").count() == 2  # both people, one plot group each
        assert details.locator(".track-plots path.series").count() >= 4
        assert details.locator(".bar-plot rect.bar").count() > 5
        assert "PCKh" in details.locator(".quality").inner_text()
        results_name = page.locator("#run-name").inner_text()
        assert re.fullmatch(r"small\.run-\d{8}-\d{6}\.mcap", results_name)
        assert (folder / results_name).is_file()
        page.locator(f'tr[data-recording="small.mcap"] .results-link[data-results="{results_name}"]').wait_for(timeout=30_000)
        page.screenshot(path=str(tmp_path / "studio.png"), full_page=True)

        with page.expect_popup(timeout=120_000) as popup_info:
            page.locator('#run-view button[data-open="annotate"]').click()
        annotator = popup_info.value
        annotator.wait_for_url(re.compile(r"http://127\.0\.0\.1:\d+/"), timeout=120_000)
        annotator.wait_for_function("document.title.includes('small.mcap')", timeout=60_000)
        tools = page.evaluate("fetch('/api/tools').then(r => r.json())")["running"]
        assert [t["tool"] for t in tools] == ["annotate"] and tools[0]["results"] == results_name

        with page.expect_popup() as report_info:
            page.locator("#report-link").click()
        report = report_info.value
        report.locator("svg.plot").first.wait_for(timeout=60_000)

        write_recording(folder / "long.mcap", frames=3000, depth=False)  # a run long enough to cancel (5 min of 10 fps)
        long_row = page.locator('tr[data-recording="long.mcap"]')
        long_row.wait_for(timeout=30_000)
        long_row.locator(".run-button").click()
        page.locator("#run-recording", has_text="long.mcap").wait_for()
        form.locator("select[name=tracker]").select_option("gt")
        form.locator("#start-run").click()
        running = page.locator('#runs tr[data-state="running"]')
        running.wait_for(timeout=120_000)
        page.wait_for_function("Number(document.querySelector('#runs tr[data-state=\"running\"] progress')?.value) > 0",
                               timeout=120_000)
        # dispatched rather than clicked: on a loaded machine the row's progress updates can keep playwright's
        # "stable" check from ever passing; the page's delegated handler sees the same bubbling click
        running.locator("button.cancel").dispatch_event("click")
        page.locator('#runs tr[data-state="cancelled"]').wait_for(timeout=120_000)
        assert not list(folder.glob("long.run-*"))  # the partial results file was discarded
    assert not [u for u in browser.blocked if "127.0.0.1" in u]
    deadline = time.monotonic() + 20
    while not _gone(tools[0]["pid"]) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _gone(tools[0]["pid"])  # the annotation tool ended with the studio (SIGTERM)


def _gone(pid: int) -> bool:
    try:
        return open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except OSError:
        return True
