"""Observation sets from results MCAPs: tracks matched to ground truth, raw observations, the stride-1 guard."""

import numpy as np
import pytest

from detta_studio.errors import DettaError
from detta_studio.evaluate.freeflight import ReplayConfig, replay
from detta_studio.evaluate.observations import cache_path, results_observations
from detta_studio.recording import channels
from detta_studio.recording.reader import Recording
from detta_studio.recording.results import McapResultsSink
from detta_studio.recording.writer import McapWriter
from detta_studio.types import GroundTruth, HeadOrientation, Skeleton, Tracks, TrackState
from detta_studio.types import Detections, FrameResult
from tests.conftest import gradient_image

FRAMES = 12


def truth_at(i: int) -> GroundTruth:
    boxes = np.array([[5.0 + i, 5.0, 20.0, 40.0], [40.0, 4.0, 20.0, 40.0]])
    tracks = Tracks([1, 2], boxes, [i, i], [TrackState.CONFIRMED] * 2)
    joints = np.repeat(boxes[:, None, :2] + 5.0, 8, axis=1)
    head = HeadOrientation([1, 2], [0.1 * i, -1.0], [1.0, 1.0])
    skeleton = Skeleton([1, 2], joints, np.ones((2, 8)), np.ones((2, 8), bool))
    return GroundTruth(tracks, np.ones(2), np.zeros(2, bool), head, skeleton, np.array([10.0, 10.0]))


@pytest.fixture()
def recording(tmp_path):
    path = tmp_path / "scene.mcap"
    with McapWriter(path) as writer:
        for i in range(FRAMES):
            t = i * 100_000_000
            writer.write_rgb(channels.COLOR, t, gradient_image(i))
            for topic, message in channels.encode_ground_truth(i, t, truth_at(i)).items():
                writer.write_json(topic, t, message)
    return path


def write_results(recording_path, out, config):
    """A tracker whose ids (10, 11) differ from the truth's and whose boxes are 1 px off; raw observations:
    head yaw 0.3 rad off for track 10, skeletons exact; track 11 has no head observation."""
    with Recording(recording_path) as recording, McapResultsSink(out, recording, config) as sink:
        for frame in recording.frames():
            truth = truth_at(frame.index)
            tracks = Tracks([11, 10], truth.tracks.boxes[::-1] + 1.0, [0, 0], [TrackState.CONFIRMED] * 2)
            head_raw = HeadOrientation([10], [0.1 * frame.index + 0.3], [2.0])
            skeleton_raw = Skeleton([11, 10], truth.skeleton.joints_px[::-1], np.ones((2, 8)), np.ones((2, 8), bool))
            sink.write(FrameResult(frame, Detections.empty(), tracks, head_raw, None, skeleton_raw, None, truth))


def test_tracks_are_matched_to_the_truth_and_observations_land_in_their_column(recording, tmp_path):
    out = tmp_path / "results.mcap"
    write_results(recording, out, {"schedule": {"head_stride": 1, "skeleton_stride": 1}})
    observations = results_observations(out)
    assert observations.tracks == 2 and observations.frames == FRAMES and observations.alive.all()
    assert observations.description["matched_track_frames"] == 2 * FRAMES
    column_10 = 0  # ids sorted: 10, 11
    np.testing.assert_allclose(observations.truth_yaw[:, column_10], 0.1 * np.arange(FRAMES))  # track 10 is person 1
    np.testing.assert_allclose(observations.raw_yaw[:, column_10] - observations.truth_yaw[:, column_10], 0.3)
    assert np.isnan(observations.raw_yaw[:, 1]).all()
    np.testing.assert_allclose(observations.raw_joints, observations.truth_joints)
    result = replay(observations, ReplayConfig(raw=True))
    assert result["skeleton"]["pckh"]["mean"] == 100.0
    assert result["head"]["pco"] == 50.0  # track 10 within 45°, track 11 never observed
    assert result["head"]["mae_deg"] == pytest.approx((np.rad2deg(0.3) + 180.0) / 2)


def test_results_made_in_free_flight_are_refused(recording, tmp_path):
    out = tmp_path / "stride2.mcap"
    write_results(recording, out, {"schedule": {"head_stride": 2, "skeleton_stride": 1}})
    with pytest.raises(DettaError, match="stride-1"):
        results_observations(out)
    with pytest.raises(DettaError, match="not a results MCAP"):
        results_observations(recording)


def test_cache_names_change_with_the_configuration(recording, tmp_path):
    first = cache_path(recording, {"head": "biternion"}, tmp_path)
    assert first == cache_path(recording, {"head": "biternion"}, tmp_path)
    assert first != cache_path(recording, {"head": "none"}, tmp_path)


def test_the_cache_key_holds_the_precision_blazepose_and_the_head_resolve_to_on_this_machine():
    from detta_studio.analyze.openvino_cpu import cpu_has_bf16, resolved_precision
    from detta_studio.evaluate.observations import observation_cache_key
    from detta_studio.pipeline import PipelineConfig

    default = observation_cache_key(PipelineConfig(skeleton="blazepose"))
    assert default["skeleton_precision"] == resolved_precision("blazepose", None) in ("bf16", "f32")
    assert observation_cache_key(PipelineConfig(skeleton="blazepose", skeleton_options={"precision": "f32"}))[
        "skeleton_precision"] == "f32"
    assert "skeleton_precision" not in observation_cache_key(PipelineConfig(skeleton="mediapipe"))
    assert default["head_backend"] == (["openvino", "bf16"] if cpu_has_bf16() else ["onnx", None])
    assert observation_cache_key(PipelineConfig(head_options={"backend": "onnx"}))["head_backend"] == ["onnx", None]
    assert "head_backend" not in observation_cache_key(PipelineConfig(head="none"))


def test_quality_sink_scores_filtered_every_frame_and_raw_only_where_observed(recording, tmp_path):
    from detta_studio.evaluate.quality import AttributeQualitySink, format_quality

    sink = AttributeQualitySink()
    with Recording(recording) as source:
        for frame in source.frames():
            truth = truth_at(frame.index)
            tracks = Tracks([11, 10], truth.tracks.boxes[::-1] + 1.0, [0, 0], [TrackState.CONFIRMED] * 2)
            raw = HeadOrientation([10], [0.1 * frame.index + 1.0], [1.0]) if frame.index % 2 else HeadOrientation.empty()
            filtered = HeadOrientation([10, 11], [0.1 * frame.index + 0.2, -1.0], [1.0, 1.0])
            joints = Skeleton([11], truth.skeleton.joints_px[1:] + 3.0, np.ones((1, 8)), np.ones((1, 8), bool))
            sink.write(FrameResult(frame, Detections.empty(), tracks, raw, filtered, joints, joints, truth))
    quality = sink.result()
    assert quality["frames"] == FRAMES and quality["matched_track_frames"] == 2 * FRAMES
    assert quality["head"]["raw"]["n"] == FRAMES // 2 and quality["head"]["raw"]["pco"] == 0.0  # 57° off: outside 45°
    assert quality["head"]["filtered"]["n"] == 2 * FRAMES and quality["head"]["filtered"]["pco"] == 100.0
    assert quality["skeleton"]["raw"]["n"] == 8 * FRAMES  # raw: only the observed person
    assert quality["skeleton"]["filtered"]["n"] == 16 * FRAMES  # filtered: person 1 has no estimate, a miss
    assert quality["skeleton"]["filtered"]["pckh"]["mean"] == 50.0
    assert quality["skeleton"]["raw"]["offset_px"] == pytest.approx(np.hypot(3.0, 3.0))
    assert "filtered" in format_quality(quality)


def test_a_recording_with_ground_truth_tracks_only_is_refused_before_the_modules_run(tmp_path, capsys):
    """MOTChallenge imports have ground-truth boxes but no head yaw or skeletons: nothing the free-flight tables
    score. Refused at once, naming the recording (not a cache file made by a full stride-1 run)."""
    from detta_studio.cli import main
    from detta_studio.evaluate.observations import recording_observations
    from detta_studio.pipeline import PipelineConfig

    path = tmp_path / "boxes-only.mcap"
    with McapWriter(path) as writer:
        for i in range(FRAMES):
            t = i * 100_000_000
            writer.write_rgb(channels.COLOR, t, gradient_image(i))
            boxes_only = GroundTruth(truth_at(i).tracks, np.ones(2), np.zeros(2, bool))
            for topic, message in channels.encode_ground_truth(i, t, boxes_only).items():
                writer.write_json(topic, t, message)
    cache = tmp_path / "cache"
    with pytest.raises(DettaError, match=r"boxes-only\.mcap: no ground-truth head yaw \(/detta/gt/head\) or skeletons"):
        recording_observations(path, PipelineConfig(detector="hog"), progress=False, directory=cache)
    assert not cache.exists()
    assert main(["eval", "freeflight", "--source", str(path), "--no-progress"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and str(path) in error[0] and "cache" not in error[0]
