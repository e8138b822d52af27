"""The Rerun sink writes an .rrd that Rerun verifies and reads back with the logged values, on both timelines."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
import rerun.chunk

from detta_studio.errors import DettaError
from detta_studio.geometry import head_arrow_vector
from detta_studio.recording.reader import Recording
from detta_studio.recording.results import read_results
from detta_studio.viz.options import RerunOutput
from detta_studio.viz.replay import frame_results
from detta_studio.viz.rerun_sink import RerunConfig, RerunSink, track_colors
from detta_studio.viz.rerun_viewer import rerun_binary


def _columns(path) -> dict[str, dict[str, list]]:
    """Entity path → component or timeline name → values of every row, in the order written."""
    found: dict[str, dict[str, list]] = {}
    for chunk in rerun.chunk.RrdReader(path).store().stream():
        batch = chunk.to_record_batch()
        columns = found.setdefault(chunk.entity_path, {})
        for name, column in zip(batch.schema.names, batch.columns):
            columns.setdefault(name, []).extend(column.to_pylist())
    return found


def _write_rrd(results_path, rrd_path, **config) -> None:
    with frame_results(results_path) as (results, _), RerunSink.open(rrd_path, config=RerunConfig(**config)) as sink:
        for result in results:
            sink.write(result)


@pytest.fixture(scope="module")
def rrd(viz_results, tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "results.rrd"
    _write_rrd(viz_results, path, flush_every=7)  # several flushes, one partial
    return path


def test_rerun_verifies_the_file(rrd):
    result = subprocess.run([str(rerun_binary()), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr


def test_every_stage_is_logged_per_frame_on_both_timelines(rrd, viz_results):
    columns = _columns(rrd)
    stored = read_results(Recording(viz_results))
    image = columns["/camera/image"]
    assert image["frame"] == list(range(24))
    assert image["time"][0] is not None and len(image["EncodedImage:blob"]) == 24
    tracks = columns["/camera/image/tracks"]
    frame_5 = tracks["frame"].index(5)
    x, y, w, h = stored.tracks[5].boxes[0]
    np.testing.assert_allclose(tracks["Boxes2D:centers"][frame_5][0], [x + w / 2, y + h / 2])
    assert tracks["Boxes2D:labels"][frame_5] == ["1", "2"]
    assert tracks["Boxes2D:colors"][frame_5][0] == int.from_bytes(track_colors(np.array([1]))[0].tobytes(), "big")
    assert len(tracks["Boxes2D:centers"][tracks["frame"].index(20)]) == 1  # person 2 left after frame 15
    for entity in ("/camera/image/detections", "/camera/image/gt/boxes", "/camera/image/head/raw",
                   "/camera/image/head/filtered", "/camera/image/gt/head"):
        assert len(columns[entity]["frame"]) == 24, entity


def test_head_arrows_follow_the_projects_drawing(rrd, viz_results):
    columns = _columns(rrd)["/camera/image/head/raw"]
    stored = read_results(Recording(viz_results))
    head, skeleton = stored.head_raw[3], stored.skeleton_raw[3]
    width = stored.tracks[3].boxes[0, 2]
    row = columns["frame"].index(3)
    np.testing.assert_allclose(columns["Arrows2D:vectors"][row][0], head_arrow_vector(head.yaw_rad[0], max(12.0, 0.6 * width)))
    np.testing.assert_allclose(columns["Arrows2D:origins"][row][0], skeleton.joints_px[0, 0])  # from the head joint


def test_skeletons_use_the_annotation_context_and_clear_when_a_track_ends(rrd):
    columns = _columns(rrd)
    context = columns["/"]["AnnotationContext:context"][0][0]  # row 0, its one context
    classes = {c["class_id"]: c for c in context}
    assert set(classes) == {1, 2, 3}
    assert [k["label"] for k in classes[1]["class_description"]["keypoint_annotations"]][:2] == ["head", "neck"]
    assert len(classes[1]["class_description"]["keypoint_connections"]) == 7
    skeleton = columns["/camera/image/skeleton/raw/track_2"]
    frames = [f for f in skeleton["frame"] if f is not None]
    positions = [p for p, f in zip(skeleton["Points2D:positions"], skeleton["frame"]) if f is not None]
    assert frames == list(range(17))  # frames 0..15, then one empty row at 16
    assert len(positions[15]) in (7, 8) and positions[16] == []
    keypoints = [k for k, f in zip(skeleton["Points2D:keypoint_ids"], skeleton["frame"]) if f is not None]
    assert keypoints[1] == list(range(8)) and keypoints[0] == [0, 1, 2, 3, 4, 5, 6]  # frame 0 hides the right wrist


def test_curves_hold_raw_filtered_truth_and_errors(rrd, viz_results):
    columns = _columns(rrd)
    stored = read_results(Recording(viz_results))
    yaw = columns["/curves/yaw_deg/track_1/raw"]
    assert len([f for f in yaw["frame"] if f is not None]) == 24
    np.testing.assert_allclose(yaw["Scalars:scalars"][yaw["frame"].index(4)], [np.rad2deg(stored.head_raw[4].yaw_rad[0])])
    truth = columns["/curves/yaw_deg/track_1/gt"]
    np.testing.assert_allclose(truth["Scalars:scalars"][truth["frame"].index(4)], [np.rad2deg(stored.ground_truth[4].head.yaw_rad[0])])
    error = columns["/curves/yaw_error_deg/track_1/raw"]
    expected = abs(np.rad2deg(np.angle(np.exp(1j * (stored.head_raw[4].yaw_rad[0] - stored.ground_truth[4].head.yaw_rad[0])))))
    np.testing.assert_allclose(error["Scalars:scalars"][error["frame"].index(4)], [expected])
    joints = columns["/curves/joints_px/track_1/filtered"]
    assert len(joints["Scalars:scalars"][joints["frame"].index(4)]) == 16
    joint_error = columns["/curves/joint_error_px/track_1/raw"]["Scalars:scalars"]
    assert all(len(row) == 8 for row in joint_error if row is not None)
    assert "SeriesLines:names" in columns["/curves/yaw_deg/track_1/filtered"]
    assert "SeriesPoints:names" in columns["/curves/yaw_deg/track_1/raw"]


def test_blueprint_lays_out_camera_and_curves(rrd):
    reader = rerun.chunk.RrdReader(rrd)
    blueprints = reader.blueprints()
    assert blueprints, "no blueprint in the file"
    layouts = []
    for store in blueprints:
        origins = set()
        for chunk in reader.store(store=store).stream():
            batch = chunk.to_record_batch()
            if "ViewBlueprint:space_origin" in batch.schema.names:
                origins.update(row[0] for row in batch.column(batch.schema.names.index("ViewBlueprint:space_origin")).to_pylist())
        layouts.append(origins)
    every_track = {"camera/image", "curves/yaw_deg", "curves/yaw_error_deg", "curves/joints_px", "curves/joint_error_px"}
    per_track = {f"curves/{quantity}/track_{i}" for quantity in ("yaw_deg", "yaw_error_deg", "joint_error_px") for i in (1, 2)}
    assert every_track in layouts  # the first blueprint: all tracks together
    assert every_track | per_track in layouts  # the closing one: also one tab per track


def test_ground_truth_labels_sit_at_the_top_of_the_boxes(rrd, viz_results):
    columns = _columns(rrd)
    stored = read_results(Recording(viz_results))
    labels = columns["/camera/image/gt/labels"]
    row = labels["frame"].index(4)
    x, y = stored.ground_truth[4].tracks.boxes[0][:2]
    np.testing.assert_allclose(labels["Points2D:positions"][row][0], [x, y])
    assert labels["Points2D:labels"][row][0] == "gt 1"
    assert "Boxes2D:labels" not in columns["/camera/image/gt/boxes"]  # Rerun puts box labels (track ids) below the box


def test_yaw_curves_leave_the_seam_open(tmp_path, viz_recording):
    from detta_studio.types import HeadOrientation
    from tests.viz.conftest import noisy_results

    out = tmp_path / "seam.rrd"
    yaw_deg = [170.0, 178.0, -178.0, -170.0]
    with Recording(viz_recording) as recording, RerunSink.open(out, config=RerunConfig(flush_every=2)) as sink:
        for result, value in zip(noisy_results(recording), yaw_deg):
            head = HeadOrientation(result.tracks.ids[:1], np.deg2rad([value]), np.ones(1))
            sink.write(type(result)(**{**vars(result), "head": head}))
    filtered = _columns(out)["/curves/yaw_deg/track_1/filtered"]
    values = [row[0] if row else None for row in filtered["Scalars:scalars"]]
    assert np.isnan(values[filtered["frame"].index(2)])  # 178 → -178 across a flush: a gap
    assert values[filtered["frame"].index(3)] == pytest.approx(-170.0)


def test_depth_is_logged_in_metres_when_asked_for(viz_results, viz_recording, tmp_path):
    out = tmp_path / "depth.rrd"
    with Recording(viz_recording) as recording, RerunSink.open(out, config=RerunConfig(depth=True)) as sink:
        stored = read_results(Recording(viz_results))
        for frame in recording.frames(0, 3):
            sink.write(stored.result(frame))
    depth = _columns(out)["/camera/depth"]
    assert depth["frame"] == [0, 1, 2] and "DepthImage:buffer" in depth
    assert depth["DepthImage:meter"][0] == [1.0]


def test_failed_run_leaves_no_rrd(viz_results, tmp_path):
    out = tmp_path / "x.rrd"
    with pytest.raises(RuntimeError):
        with frame_results(viz_results) as (results, _), RerunSink.open(out) as sink:
            sink.write(next(results))
            raise RuntimeError("stage failed")
    assert list(tmp_path.iterdir()) == []


def test_output_options_refuse_nothing_to_do_and_wrong_suffix(tmp_path):
    with pytest.raises(DettaError, match="--rrd FILE, --serve"):
        RerunOutput(None, serve=False)
    with pytest.raises(DettaError, match="must end in .rrd"):
        RerunOutput(tmp_path / "x.mcap")
