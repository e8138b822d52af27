"""kill -9 of a real server process in the middle of a stream of edits loses at most the request in flight."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx

from annotator.store import AnnotationStore, RecordingIdentity
from detta_studio.recording.reader import Recording
from tests.annotator.recordings import FRAMES, joints_payload

PROJECT = Path(__file__).resolve().parents[2]


def start_server(recording: Path, db: Path) -> tuple[subprocess.Popen, str]:
    """``detta annotate`` on a free port, as a user runs it; returns the process and its URL."""
    env = {**os.environ, "PYTHONPATH": str(PROJECT)}
    process = subprocess.Popen([sys.executable, "-m", "detta_studio", "annotate", str(recording), "--db", str(db), "--port", "0"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=PROJECT)
    deadline = time.monotonic() + 60
    for line in process.stdout:
        if line.startswith("open http"):
            return process, line.split()[1]
        if time.monotonic() > deadline:
            break
    process.kill()
    raise AssertionError(f"the server did not start: {process.stderr.read()}")


def edit_until_killed(url: str, start: int, acknowledged: list[dict]) -> None:
    """PUTs one new row after another until the server goes away, recording every acknowledged row."""
    with httpx.Client(base_url=url, timeout=10) as client:
        for n in range(start, start + 10_000):
            box = [10.0 + n % 50, 20.0, 40.0, 100.0]
            try:
                response = client.put(f"/api/frames/{n % FRAMES}/annotations/{n}",
                                      json={"box": box, "head_yaw_deg": float(n % 180), "joints": joints_payload(box, occluded=n % 8)})
            except httpx.HTTPError:
                return
            assert response.status_code == 200, response.text
            acknowledged.append(response.json())


def test_kill_9_loses_at_most_the_request_in_flight(tmp_path, recording_path):
    db = tmp_path / "durable.sqlite"
    acknowledged: list[dict] = []
    for round_number, kill_after in enumerate((25, 60)):
        process, url = start_server(recording_path, db)
        before = len(acknowledged)
        writer = threading.Thread(target=edit_until_killed, args=(url, 1000 * (round_number + 1), acknowledged))
        writer.start()
        deadline = time.monotonic() + 60
        while len(acknowledged) < before + kill_after and writer.is_alive() and time.monotonic() < deadline:
            time.sleep(0.002)
        os.kill(process.pid, signal.SIGKILL)  # while the writer keeps sending
        process.wait(timeout=10)
        writer.join(timeout=30)
        process.stdout.close()
        process.stderr.close()
        assert len(acknowledged) >= before + kill_after

    with sqlite3.connect(db) as raw:
        assert raw.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    with Recording(recording_path) as recording, AnnotationStore(db, RecordingIdentity.of(recording)) as store:
        stored = {(r.frame, r.track_id): r.to_json() for r in store.all()}
    for row in acknowledged:  # every acknowledged edit is there, exactly as the server answered
        assert stored[(row["frame"], row["track_id"])] == row
    assert len(stored) - len(acknowledged) <= 2  # at most the one request in flight per kill
