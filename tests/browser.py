"""Headless Debian Chromium for the browser tests: a fresh profile whose requests off 127.0.0.1 are aborted and
recorded (nothing is downloaded; the flags are those that work on this machine, see NOTES-deps)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import pytest

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]
LOCAL = ("http://127.0.0.1", "ws://127.0.0.1", "data:", "blob:", "about:blank")
"""URL prefixes a page may load; every other request is aborted and listed in the context's ``blocked``."""


@contextlib.contextmanager
def loopback_context(profile: Path, width: int, height: int) -> Iterator:
    """A Chromium browser context with its own ``profile`` folder and a ``width`` × ``height`` viewport; its
    ``blocked`` attribute lists the aborted non-loopback URLs. Skips the test when Chromium is absent."""
    if not CHROMIUM.is_file():
        pytest.skip(f"{CHROMIUM} is absent (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(profile), executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS,
            viewport={"width": width, "height": height})
        context.blocked = []
        context.route("**/*", lambda route: route.continue_() if route.request.url.startswith(LOCAL)
                      else (context.blocked.append(route.request.url), route.abort()))
        try:
            yield context
        finally:
            context.close()
