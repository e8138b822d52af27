"""The annotation tool's latency: frame image fetch and annotation PUT, p50/p95, with 10,000 annotations in the db.

Runs `detta annotate` as a real server process and calls it over HTTP (keep-alive), as the browser does:
image fetches of frames not read yet (``first``) and of frames read before (``cached``), PUTs that change an
existing row (with its version), and, for comparison, ``GET /api/frames/{i}/annotations`` (a frame's rows). With --browser it
also opens the UI in headless Chromium and times a frame change (key press to the frame drawn), stepping frame by
frame and jumping to random frames. Default recording: TUD-Campus (640x480, from ../shared/data) if present, else a
generated 640x480 one.
Examples:
  detta bench annotator --json /tmp/annotator.json
  detta bench annotator --browser
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from detta_studio.paths import PROJECT_ROOT, SHARED_DATA


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", nargs="?", help="MCAP to serve (default: TUD-Campus if present, else generated)")
    parser.add_argument("--rows", type=int, default=10_000, help="annotations in the db (default 10000)")
    parser.add_argument("--requests", type=int, default=300, help="timed requests of each kind (default 300)")
    parser.add_argument("--browser", action="store_true", help="also time frame changes in headless Chromium")


def _percentiles(samples_s: list[float]) -> dict:
    ms = np.asarray(samples_s) * 1000.0
    return {"p50": float(np.percentile(ms, 50)), "p95": float(np.percentile(ms, 95)), "n": len(ms)}


def _recording(folder: Path, requested: str | None) -> tuple[Path, str]:
    from detta_studio.recording import channels
    from detta_studio.recording.importers import import_motchallenge
    from detta_studio.recording.writer import McapWriter

    if requested:
        return Path(requested), requested
    tud = SHARED_DATA / "mot15" / "TUD-Campus"
    path = folder / "bench.mcap"
    if (tud / "img1").is_dir():
        import_motchallenge(tud, path, progress=False)
        return path, "TUD-Campus (imported)"
    generator = np.random.default_rng(0)
    with McapWriter(path) as writer:
        for i in range(200):
            rgb = np.clip(generator.normal(120, 40, (480, 640, 3)), 0, 255).astype(np.uint8)
            writer.write_rgb(channels.COLOR, int(i * 1e9 / 25), rgb)
    return path, "generated 640x480 noise, 200 frames"


def _fill_db(recording_path: Path, db: Path, rows: int) -> int:
    """``rows`` annotations spread over all frames (boxes, yaw, joints); returns the number of tracks used."""
    from annotator.model import Annotation
    from annotator.store import AnnotationStore, RecordingIdentity
    from detta_studio.recording.reader import Recording

    with Recording(recording_path) as recording:
        identity = RecordingIdentity.of(recording)
    tracks = math.ceil(rows / identity.frames)
    generator = np.random.default_rng(1)
    annotations = []
    for n in range(rows):
        frame, track = n % identity.frames, n // identity.frames
        x, y = generator.uniform(0, identity.width - 60), generator.uniform(0, identity.height - 150)
        joints = tuple((float(x + 30), float(y + 10 + 12 * j), 2) for j in range(8))
        annotations.append(Annotation(frame, track, (float(x), float(y), 60.0, 150.0), float(generator.uniform(-180, 180)), joints))
    with AnnotationStore(db, identity) as store:
        store.add(annotations, "bench", f"{rows} rows")
    return tracks


def _start_server(recording: Path, db: Path) -> tuple[subprocess.Popen, str]:
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    process = subprocess.Popen([sys.executable, "-m", "detta_studio", "annotate", str(recording), "--db", str(db), "--port", "0"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    for line in process.stdout:
        if line.startswith("open http"):
            return process, line.split()[1]
    process.wait()
    from detta_studio.errors import DettaError

    raise DettaError(f"the annotation server did not start: {process.stderr.read().strip()}")


def _time(call) -> float:
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


def _http(url: str, frames: int, requests: int) -> dict:
    import httpx

    shuffled = random.Random(2).sample(range(frames), frames)
    first, cached, rows_of_frame, puts = [], [], [], []
    with httpx.Client(base_url=url, timeout=30) as client:
        def fetch(frame: int) -> None:
            response = client.get(f"/api/frames/{frame}/image")
            assert response.status_code == 200 and len(response.content) > 1000

        for frame in shuffled:  # every frame once: the server reads it (and the next ones) from the MCAP
            first.append(_time(lambda: fetch(frame)))
        picks = random.Random(3)
        for _ in range(requests):
            rows_of_frame.append(_time(lambda: client.get(f"/api/frames/{picks.randrange(frames)}/annotations").raise_for_status()))
            cached.append(_time(lambda: fetch(picks.randrange(frames))))
        rows = client.get("/api/annotations", params={"first": 0, "last": min(frames - 1, 1999)}).json()["annotations"]
        for n in range(requests):
            row = rows[n % len(rows)]
            payload = {"box": row["box"], "head_yaw_deg": float(n % 360 - 179), "joints": row["joints"], "version": row["version"]}

            def put() -> None:
                response = client.put(f"/api/frames/{row['frame']}/annotations/{row['track_id']}", json=payload,
                                      headers={"X-Detta-Client": "bench"})
                assert response.status_code == 200, response.text
                row["version"] = response.json()["version"]

            puts.append(_time(put))
    return {"image_first_ms": _percentiles(first), "image_cached_ms": _percentiles(cached),
            "put_ms": _percentiles(puts), "frame_rows_ms": _percentiles(rows_of_frame)}


def _browser(url: str, frames: int, requests: int) -> dict:
    """Frame-change times measured by the UI itself (window.annotator.frameTimes: change → frame drawn)."""
    from detta_studio.errors import DettaError

    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise DettaError("--browser needs playwright (pip install -e '.[dev]') and /usr/bin/chromium") from None
    if not Path("/usr/bin/chromium").is_file():
        raise DettaError("--browser needs /usr/bin/chromium (apt-get install -y chromium)")

    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync"]
    with tempfile.TemporaryDirectory() as profile, sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(profile, executable_path="/usr/bin/chromium", args=flags,
                                                                headless=True, viewport={"width": 1280, "height": 800})
        page = context.new_page()
        page.goto(url)
        page.wait_for_function("window.annotator && window.annotator.state.image !== null", timeout=30_000)
        steps = min(requests, frames - 1)
        page.evaluate("window.annotator.frameTimes.length = 0")
        for count in range(1, steps + 1):
            page.keyboard.press("ArrowRight")
            page.wait_for_function("n => window.annotator.frameTimes.length >= n", arg=count)
        step = page.evaluate("window.annotator.frameTimes.slice()")
        page.evaluate("window.annotator.frameTimes.length = 0")
        picks = random.Random(4)
        for _ in range(min(requests, 100)):
            page.evaluate("frame => window.annotator.goTo(frame)", picks.randrange(frames))
        jump = page.evaluate("window.annotator.frameTimes.slice()")
        context.close()
    return {"step_ms": _percentiles(np.asarray(step) / 1000.0), "jump_ms": _percentiles(np.asarray(jump) / 1000.0)}


def _commit_cost(folder: Path, commits: int) -> dict:
    """Bare SQLite insert + commit in WAL mode, synchronous FULL vs NORMAL, on the disk the db lives on."""
    import sqlite3

    result = {}
    for mode in ("FULL", "NORMAL"):
        db = sqlite3.connect(folder / f"commit-{mode}.sqlite", isolation_level=None)
        db.execute("PRAGMA journal_mode = WAL")
        db.execute(f"PRAGMA synchronous = {mode}")
        db.execute("CREATE TABLE t (x INTEGER)")
        samples = []
        for n in range(commits):
            def commit() -> None:
                db.execute("BEGIN IMMEDIATE")
                db.execute("INSERT INTO t VALUES (?)", (n,))
                db.execute("COMMIT")

            samples.append(_time(commit))
        db.close()
        result[f"commit_{mode.lower()}_ms"] = _percentiles(samples)
    return result


def run(args: argparse.Namespace) -> dict:
    from detta_studio.recording.reader import Recording

    with tempfile.TemporaryDirectory() as folder:
        recording, described = _recording(Path(folder), args.recording)
        with Recording(recording) as opened:
            info = opened.info
        db = Path(folder) / "bench.sqlite"
        tracks = _fill_db(recording, db, args.rows)
        process, url = _start_server(recording, db)
        try:
            result = {
                "recording": described, "frames": info.frame_count, "width": info.width, "height": info.height,
                "rows_in_db": args.rows, "tracks_in_db": tracks, **_http(url, info.frame_count, args.requests),
            }
            if args.browser:
                result["browser"] = _browser(url, info.frame_count, args.requests)
            result.update(_commit_cost(Path(folder), args.requests))
        finally:
            process.terminate()
            process.wait(timeout=10)
            process.stdout.close()
            process.stderr.close()
    result["machine"] = f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"
    return result


def format_table(result: dict) -> str:
    lines = [
        f"{result['recording']}: {result['frames']} frames {result['width']}x{result['height']}, "
        f"{result['rows_in_db']} annotations in the db ({result['tracks_in_db']} tracks)",
        f"{'request':<44} {'p50 ms':>8} {'p95 ms':>8} {'n':>6}",
    ]
    named = [("GET image, frame not read yet", result["image_first_ms"]),
             ("GET image, frame read before", result["image_cached_ms"]),
             ("GET a frame's annotations", result["frame_rows_ms"]),
             ("PUT annotation (with version)", result["put_ms"])]
    if "browser" in result:
        named += [("browser: next frame (key → drawn; < 50)", result["browser"]["step_ms"]),
                  ("browser: jump to a random frame (< 50)", result["browser"]["jump_ms"])]
    named += [("bare SQLite commit, synchronous=FULL", result["commit_full_ms"]),
              ("bare SQLite commit, synchronous=NORMAL", result["commit_normal_ms"])]
    for name, figures in named:
        lines.append(f"{name:<44} {figures['p50']:>8.2f} {figures['p95']:>8.2f} {figures['n']:>6}")
    return "\n".join(lines)
