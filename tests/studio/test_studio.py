"""The studio's server without a browser: the folder listing (recordings vs results, pairing, annotation progress,
files dropped in later), names that are not listed, the Host / Origin guard, run options, cancelling a run."""

from __future__ import annotations

import time

import pytest
from fastapi.testclient import TestClient

from annotator.model import Annotation
from annotator.store import AnnotationStore, RecordingIdentity, default_db_path
from detta_studio.recording.reader import Recording
from detta_studio.pipeline_options import detector_for_channels
from detta_studio.studio.app import StudioConfig, create_app
from detta_studio.studio.jobs import RunOptions, RunQueue
from tests.viz.conftest import write_recording, write_results


@pytest.fixture()
def folder(tmp_path):
    folder = tmp_path / "recordings"
    folder.mkdir()
    write_recording(folder / "small.mcap")
    write_results(folder / "small.mcap", folder / "small.results.mcap")
    return folder


@pytest.fixture()
def client(folder):
    app = create_app(StudioConfig(folder))
    with TestClient(app, base_url="http://127.0.0.1") as client:  # its lifespan ends runs and tools
        yield client


def test_lists_recordings_with_their_results_and_annotation_progress(folder, client):
    with Recording(folder / "small.mcap") as recording:
        identity = RecordingIdentity.of(recording)
    with AnnotationStore(default_db_path(folder / "small.mcap"), identity) as store:
        store.put(Annotation(frame=3, track_id=7, box=(1.0, 2.0, 30.0, 60.0), keyframe=True), None)
    listing = client.get("/api/recordings").json()["recordings"]
    assert [r["name"] for r in listing] == ["small.mcap"]  # the results file is not a recording
    small = listing[0]
    assert small["frames"] == 24 and small["duration_s"] == pytest.approx(2.3)
    assert small["channels"] == {"depth": True, "calibration": True, "ground_plane": True, "ground_truth": True,
                                 "public_detections": False}
    assert [r["name"] for r in small["results"]] == ["small.results.mcap"]
    assert small["annotations"]["tracks"] == 1 and small["annotations"]["keyframes"] == 1

    write_recording(folder / "later.mcap", frames=5, depth=False)
    names = [r["name"] for r in client.get("/api/recordings").json()["recordings"]]
    assert names == ["later.mcap", "small.mcap"]
    thumbnail = client.get("/api/recordings/later.mcap/thumbnail")
    assert thumbnail.status_code == 200 and thumbnail.content[:2] == b"\xff\xd8"


def test_names_not_listed_are_refused(client):
    assert client.get("/api/recordings/..%2Fsmall.mcap/thumbnail").status_code == 404
    assert client.get("/api/results/small.mcap/summary").status_code == 404  # a recording, not a results file
    assert client.post("/api/runs", json={"recording": "/etc/passwd"}).status_code == 404
    assert client.post("/api/open", json={"tool": "annotate", "recording": "nope.mcap"}).status_code == 404


def test_summary_and_report_of_a_results_file(client):
    summary = client.get("/api/results/small.results.mcap/summary").json()
    assert summary["quality"]["head"]["raw"]["n"] > 0
    assert set(summary["tracks"]) == {"1", "2"}
    report = client.get("/results/small.results.mcap/report.html")
    assert report.status_code == 200 and "renderRun(" in report.text


def test_host_and_origin_guard(client):
    assert client.get("/api/recordings", headers={"Host": "evil.example"}).status_code == 400
    refused = client.post("/api/runs", json={"recording": "small.mcap"}, headers={"Origin": "http://evil.example"})
    assert refused.status_code == 403


def test_bad_run_options_get_422_naming_the_problem(client):
    response = client.post("/api/runs", json={"recording": "small.mcap", "options": {"detector": "nope"}})
    assert response.status_code == 422 and "nope" in response.json()["detail"]
    assert client.post("/api/runs", json={"recording": "small.mcap", "options": {"stride": 0}}).status_code == 422
    assert client.post("/api/runs", json={"recording": "small.mcap", "extra": 1}).status_code == 422


def test_default_detector_follows_the_channels():
    assert detector_for_channels(public_detections=True, depth=True, calibration=True, ground_plane=True) == "replay"
    assert detector_for_channels(public_detections=False, depth=True, calibration=True, ground_plane=True) == "depth"
    assert detector_for_channels(public_detections=False, depth=True, calibration=False, ground_plane=True) == "hog"
    # A robot's recording: depth and CameraInfo but no ground plane, which the depth detector needs.
    assert detector_for_channels(public_detections=False, depth=True, calibration=True, ground_plane=False) == "hog"


def test_a_cancelled_run_leaves_no_file(tmp_path):
    path = write_recording(tmp_path / "long.mcap", frames=300, depth=False)
    queue = RunQueue()
    try:
        run = queue.submit(path, RunOptions(tracker="gt", head="none", skeleton="none"))
        deadline = time.monotonic() + 60
        while run.frames_done == 0 and time.monotonic() < deadline:
            time.sleep(0.001)
        queue.cancel(run.id)
        while run.state in ("queued", "running") and time.monotonic() < deadline:
            time.sleep(0.01)
        assert run.state == "cancelled"
        assert 0 < run.frames_done < 300
        assert sorted(p.name for p in tmp_path.iterdir()) == ["long.mcap"]  # no results file, no temporary

        done = queue.submit(path, RunOptions(tracker="gt", head="none", skeleton="none", max_frames=10))
        while done.state in ("queued", "running") and time.monotonic() < deadline:
            time.sleep(0.01)
        assert done.state == "done" and done.frames_done == 10
        assert (tmp_path / done.results).is_file()
    finally:
        queue.close()


def test_results_names_never_collide(tmp_path):
    from datetime import datetime, timezone

    from detta_studio.studio.jobs import results_name

    now = datetime(2026, 12, 23, 22, 0, 5, tzinfo=timezone.utc)
    recording = tmp_path / "scene.mcap"
    assert results_name(recording, now=now) == "scene.run-20261223-220005.mcap"
    (tmp_path / "scene.run-20261223-220005.mcap").touch()
    assert results_name(recording, now=now) == "scene.run-20261223-220005-2.mcap"
    assert results_name(recording, {"scene.run-20261223-220005-2.mcap"}, now) == "scene.run-20261223-220005-3.mcap"


def test_the_run_form_offers_the_pipelines_defaults(client):
    from detta_studio.analyze import DEFAULT_SKELETON_MODULE

    choices = client.get("/api/choices").json()
    assert choices["default_skeleton"] == DEFAULT_SKELETON_MODULE and DEFAULT_SKELETON_MODULE in choices["skeleton"]
    assert choices["default_detector"]["small.mcap"] in choices["detector"]
    # A run asked for without options gets the same skeleton module (the API's defaults are RunOptions').
    assert RunOptions().skeleton == DEFAULT_SKELETON_MODULE
    schema = client.get("/openapi.json").json()["components"]["schemas"]["RunOptionsBody"]["properties"]
    assert {name: field["default"] for name, field in schema.items()} == vars(RunOptions())
