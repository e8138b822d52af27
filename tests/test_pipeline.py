"""The pipeline wiring: config → stages → FrameResults → sinks, timing, the results MCAP, the CLI."""

import json

import numpy as np
import pytest

from detta_studio.cli import main
from detta_studio.pipeline import PipelineConfig, ScheduleConfig, ground_truth_tracks, run_pipeline
from detta_studio.recording import channels
from detta_studio.recording.reader import Recording
from detta_studio.types import TrackState


@pytest.fixture(scope="module")
def tud_recording(tud_campus, tmp_path_factory):
    from detta_studio.recording.importers import import_any

    path = tmp_path_factory.mktemp("tud") / "tud.mcap"
    import_any(tud_campus, path, progress=False)
    return path


class Collect:
    """A sink that keeps every FrameResult."""

    def __init__(self):
        self.results = []

    def write(self, result):
        self.results.append(result)


def test_ground_truth_tracks_feed_the_sinks_frame_by_frame(tud_recording):
    config = PipelineConfig(tracker="gt", head="none", skeleton="none")
    sink = Collect()
    with Recording(tud_recording) as recording:
        truth = recording.ground_truth()
        stats = run_pipeline(recording, config, [sink], progress=False, frames=(5, 25))
    assert [r.frame.index for r in sink.results] == list(range(5, 25))
    for result in sink.results:
        scored = ~truth[result.frame.index].ignore
        assert result.tracks.ids.tolist() == truth[result.frame.index].tracks.ids[scored].tolist()
        assert (result.tracks.state == TrackState.CONFIRMED).all()
        assert result.head is None and result.skeleton is None
        assert set(result.timings_s) == {"read", "detect", "track", "head", "skeleton", "filter"}  # the sinks come after
    report = stats.to_json(config, str(tud_recording))
    assert report["frames"] == 20 and report["hz"] > 0
    assert report["config"]["tracker"] == "gt" and report["config"]["filter"]["kind"] == "gh"
    assert report["tracks"]["ids"] == len({int(i) for r in sink.results for i in r.tracks.ids})


def test_detta_run_writes_results_and_stats(tud_recording, tmp_path):
    out, stats = tmp_path / "results.mcap", tmp_path / "stats.json"
    assert main(["run", str(tud_recording), "--out", str(out), "--tracker", "gt", "--head", "none", "--skeleton", "none",
                 "--stride", "2", "--filter", "kalman", "--json", str(stats), "--no-progress"]) == 0
    report = json.loads(stats.read_text())
    assert report["frames"] == 71
    assert report["config"]["schedule"]["head_stride"] == 2 and report["config"]["schedule"]["skeleton_stride"] == 2
    assert report["config"]["filter"]["kind"] == "kalman"
    assert set(report["stages"]) == {"read", "detect", "track", "head", "skeleton", "filter", "sinks"}
    with Recording(out) as results:
        assert len(results) == 71 and results.has_topic(channels.TRACKS)
        assert json.loads(results.metadata[channels.METADATA_CONFIG]["json"])["filter"]["kind"] == "kalman"
    assert main(["run", str(tud_recording), "--out", str(out), "--stride", "0", "--tracker", "gt"]) == 2
    assert main(["run", str(tud_recording), "--out", str(out), "--head-options", "[1]", "--tracker", "gt"]) == 2


def test_tracks_take_and_ground_truth_tracks_keep_rows_aligned(tud_recording):
    with Recording(tud_recording) as recording:
        truth = recording.ground_truth()[0]
    tracks = ground_truth_tracks(truth)
    rows = np.arange(len(tracks)) % 2 == 0
    subset = tracks.take(rows)
    assert subset.ids.tolist() == tracks.ids[rows].tolist() and np.array_equal(subset.boxes, tracks.boxes[rows])


def test_schedule_config_refuses_bad_strides():
    with pytest.raises(ValueError):
        ScheduleConfig(head_stride=0)
    with pytest.raises(ValueError):
        ScheduleConfig(skeleton_reference_rate=0.0)


def test_detector_and_tracker_stages_give_the_same_tracks_as_tracking_alone(tud_recording):
    from detta_studio.track.run import track_recording

    sink = Collect()
    with Recording(tud_recording) as recording:
        run_pipeline(recording, PipelineConfig(detector="replay", tracker="online", head="none", skeleton="none"), [sink],
                     progress=False)
        alone = track_recording(recording, "replay", "online", progress=False)
    assert len(sink.results) == len(alone.tracks) == 71
    assert sum(len(r.tracks) for r in sink.results) > 200
    for result in sink.results:
        expected = alone.tracks[result.frame.index]
        assert result.tracks.ids.tolist() == expected.ids.tolist()
        np.testing.assert_allclose(result.tracks.boxes, expected.boxes)
        assert len(result.detections) == len(alone.detections[result.frame.index])


@pytest.fixture(scope="module")
def tiny_scene(tmp_path_factory):
    """A small synthetic recording: 30 frames of 320x240, four people (three from the first frame)."""
    from detta_studio.recording.synthetic import SceneConfig, write_synthetic_recording

    path = tmp_path_factory.mktemp("scene") / "tiny.mcap"
    write_synthetic_recording(path, SceneConfig(seed=3, duration_s=2.0, people=4, width=320, height=240, fx=262.5, fy=262.5),
                              progress=False)
    return path


@pytest.fixture(scope="module")
def module_stages(tiny_scene):
    from detta_studio.pipeline import build_stages

    with Recording(tiny_scene) as recording:
        return build_stages(PipelineConfig(tracker="gt"), recording)


def test_free_flight_with_the_real_modules_observes_each_track_every_other_frame_and_predicts_between(tiny_scene, module_stages, tmp_path):
    from detta_studio.recording.results import McapResultsSink

    config = PipelineConfig(tracker="gt", schedule=ScheduleConfig(head_stride=2, skeleton_stride=2))
    sink = Collect()
    out = tmp_path / "results.mcap"
    with Recording(tiny_scene) as recording, McapResultsSink(out, recording, config.to_json()) as results:
        stats = run_pipeline(recording, config, [sink, results], progress=False, stages=module_stages)
    seen: dict[int, list[int]] = {}
    for result in sink.results:
        observed = set(result.head_raw.track_ids.tolist())
        for track in observed:
            seen.setdefault(track, []).append(result.frame.index)
        assert set(result.head.track_ids.tolist()) <= set(result.tracks.ids.tolist())
        for track, predicted in zip(result.head.track_ids.tolist(), result.head.predicted.tolist()):
            assert predicted == (track not in observed)  # predicted exactly where no observation arrived
        assert len(result.head_raw) <= (len(result.tracks) + 1) // 2 + 1 or result.frame.index < 4
    assert seen and all(np.diff(frames).max() <= 2 for frames in seen.values() if len(frames) > 1)
    assert stats.analysed["head"] == pytest.approx(stats.track_frames / 2, abs=4)
    report = stats.to_json(config)
    assert report["stages"]["head"]["hz"] > 0 and report["stages"]["skeleton"]["hz"] > 0
    with Recording(out) as written:
        for topic in (channels.HEAD_RAW, channels.HEAD_FILTERED, channels.SKELETON_RAW, channels.SKELETON_FILTERED):
            assert written.has_topic(topic)


def test_freeflight_speed_runs_each_stride_on_the_same_frames(tiny_scene, module_stages):
    from detta_studio.evaluate.speed import freeflight_speed

    with Recording(tiny_scene) as recording:
        speed = freeflight_speed(recording, PipelineConfig(tracker="gt"), (1, 2), (0, 20), module_stages)
    one, two = speed["strides"]["1"], speed["strides"]["2"]
    assert one["frames"] == two["frames"] == 20
    assert two["analyses_per_frame"] == pytest.approx(one["analyses_per_frame"] / 2, abs=0.3)
    assert one["hz"] > 0 and speed["speedup"]["2"] > 1.0
