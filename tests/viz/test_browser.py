"""Browser tests in real headless Chromium (Debian's chromium driven by Python playwright; nothing downloaded):
the Rerun web viewer shows a served recording, the demo serves its results, and the viser page re-filters when a
g slider moves. Every request that does not go to 127.0.0.1 is aborted."""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
import time
from collections.abc import Iterator

import cv2
import numpy as np
import pytest

from detta_studio.viz.ports import free_port
from tests.browser import loopback_context

pytestmark = pytest.mark.browser

SHOWN_IMAGE_COLOURS = 10_000
"""Distinct colours above which the viewer's canvas shows a camera image (its UI alone has about a thousand)."""


@pytest.fixture()
def browser_page(tmp_path) -> Iterator:
    """A fresh Chromium page (own profile folder) whose non-loopback requests are aborted."""
    with loopback_context(tmp_path / "profile", 1280, 800) as context:
        page = context.new_page()
        page.blocked = context.blocked
        yield page


@contextlib.contextmanager
def _detta(*args: str, env: dict | None = None) -> Iterator[subprocess.Popen]:
    """``detta ARGS`` in the background; ended with SIGTERM (then SIGKILL) on exit."""
    process = subprocess.Popen([sys.executable, "-m", "detta_studio", *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True, env=env)
    try:
        yield process
    finally:
        process.terminate()
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _wait_for_line(process: subprocess.Popen, pattern: str, timeout_s: float) -> re.Match:
    """Reads the process's output until a line matches ``pattern``."""
    deadline = time.monotonic() + timeout_s
    seen = []
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line and process.poll() is not None:
            break
        seen.append(line)
        match = re.search(pattern, line)
        if match:
            return match
    raise AssertionError(f"no line matching {pattern!r}; output was:\n{''.join(seen)[-2000:]}")


def _distinct_colours(png: bytes) -> int:
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    return len(np.unique(image.reshape(-1, 3), axis=0))


def _wait_for_shown_image(page, timeout_s: float = 300.0) -> int:
    """Distinct colours of the page once the viewer's canvas shows the camera image. Whole-page screenshots: an
    element screenshot waits for the canvas to stop changing size, which a slow machine may never see in time; a
    page too busy ingesting data to answer a screenshot is still loading (tried again until the deadline)."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    page.locator("canvas").first.wait_for(timeout=60_000)
    deadline = time.monotonic() + timeout_s
    colours = 0
    while time.monotonic() < deadline:
        try:
            png = page.screenshot(timeout=30_000)
        except PlaywrightTimeout:
            continue
        colours = _distinct_colours(png)
        if colours > SHOWN_IMAGE_COLOURS:
            return colours
        time.sleep(2)
    raise AssertionError(f"the Rerun canvas shows no image ({colours} distinct colours)")


def _children(pid: int) -> list[int]:
    found = []
    for entry in filter(str.isdigit, os.listdir("/proc")):
        with contextlib.suppress(OSError):
            if int(open(f"/proc/{entry}/stat").read().rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry))
    return found


def _gone(pid: int) -> bool:
    try:
        return open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except OSError:
        return True


def test_rerun_web_viewer_shows_served_results(browser_page, viz_results):
    with _detta("rerun", str(viz_results), "--serve", "--serve-port", "0", "--grpc-port", "0", "--no-progress") as process:
        url = _wait_for_line(process, r"serving the Rerun web viewer at (\S+)", 60).group(1)
        viewers = _children(process.pid)
        browser_page.goto(url)
        assert _wait_for_shown_image(browser_page) > SHOWN_IMAGE_COLOURS
    assert viewers and all(_gone(pid) for pid in viewers)  # the rerun binary ended with detta


def test_demo_ends_by_serving_the_viewer_on_its_results(browser_page, tmp_path):
    with _detta("demo", "--out", str(tmp_path / "demo"), "--serve-port", "0", "--grpc-port", "0", "--no-progress") as process:
        url = _wait_for_line(process, r"serving the Rerun web viewer at (\S+)", 600).group(1)
        browser_page.goto(url)
        assert _wait_for_shown_image(browser_page) > SHOWN_IMAGE_COLOURS
    assert (tmp_path / "demo" / "demo.rrd").is_file()


def test_viser_page_refilters_when_a_g_slider_moves(browser_page, viz_recording, viz_results):
    port = free_port()
    with _detta("view", str(viz_recording), "--results", str(viz_results), "--port", str(port)):
        page = browser_page
        deadline = time.monotonic() + 60
        while True:
            try:
                page.goto(f"http://127.0.0.1:{port}/")
                break
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        page.get_by_text("Connected").wait_for(timeout=60_000)
        page.get_by_text("re-filtered 1×").wait_for(timeout=60_000)
        before = page.get_by_text("head error").locator("..").inner_text()
        head_g = page.locator("input[inputmode=decimal]").nth(1)  # frame, then head g
        assert head_g.input_value() == "0.5"
        head_g.fill("0.05")
        head_g.press("Enter")
        page.get_by_text("re-filtered 2×").wait_for(timeout=60_000)
        after = page.get_by_text("head error").locator("..").inner_text()
        assert after != before  # the filtered column changed
        assert not [url for url in page.blocked if "127.0.0.1" in url]
