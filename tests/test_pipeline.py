"""The pipeline wiring: config → stages → FrameResults → sinks, timing, the results MCAP, the CLI."""

import json

import numpy as np
import pytest

from detta_studio.cli import main
from detta_studio.errors import DettaError
from detta_studio.pipeline import PipelineConfig, ScheduleConfig, ground_truth_tracks, run_pipeline
from detta_studio.recording import channels
from detta_studio.recording.reader import Recording
from detta_studio.types import Detections, TrackState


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
    from detta_studio.runs.tracking import track_recording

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
    from detta_studio.synthetic import SceneConfig, write_synthetic_recording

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


def _records(path):
    """Every message of an MCAP file as (topic, log time, bytes), in file order."""
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        return [(channel.topic, message.log_time, bytes(message.data)) for _, channel, message in make_reader(stream).iter_messages()]


def _same(a, b) -> bool:
    """Two records of :mod:`detta_studio.types` (or None) hold equal arrays (NaN equal to NaN)."""
    if a is None or b is None:
        return a is b
    return all(np.array_equal(getattr(a, name), getattr(b, name), equal_nan=getattr(a, name).dtype.kind == "f")
               for name in a.__dataclass_fields__ if isinstance(getattr(a, name), np.ndarray))


@pytest.mark.parametrize("schedule", [ScheduleConfig(head_stride=2, skeleton_stride=3, adaptive=True),
                                      ScheduleConfig(head_stride=1, skeleton_stride=2)],
                         ids=["adaptive: frame by frame, calls split", "strides: frames t+1, t+2 started before frame t is done, calls whole"])
def test_the_pipelined_run_gives_the_serial_runs_results_record_for_record(tiny_scene, tmp_path, schedule):
    from detta_studio.pipeline import build_stages
    from detta_studio.recording.results import McapResultsSink

    config = PipelineConfig(detector="depth", tracker="online", schedule=schedule)
    streams, stats = {}, {}
    with Recording(tiny_scene) as recording:
        for name, workers in (("serial", None), ("pipelined", 2), ("overlapped, modules in turn", 1)):
            sink = Collect()
            stages = build_stages(config, recording, workers)  # pipelined: 2 instances per module
            with McapResultsSink(tmp_path / f"{name}.mcap", recording, config.to_json()) as results:
                stats[name] = run_pipeline(recording, config, [sink, results], progress=False, stages=stages, workers=workers)
            streams[name] = sink.results
    serial = streams["serial"]
    assert len(serial) == 30 and sum(len(r.head_raw) for r in serial) > 10 and sum(len(r.skeleton_raw) for r in serial) > 10
    for name in ("pipelined", "overlapped, modules in turn"):
        assert [r.frame.index for r in streams[name]] == list(range(30))
        for one, other in zip(serial, streams[name]):
            for field_name in ("detections", "tracks", "head_raw", "head", "skeleton_raw", "skeleton"):
                assert _same(getattr(one, field_name), getattr(other, field_name)), (name, one.frame.index, field_name)
        assert stats[name].analysed == stats["serial"].analysed
        assert _records(tmp_path / f"{name}.mcap") == _records(tmp_path / "serial.mcap")
        assert len(stats[name].latency_s) == 30


@pytest.mark.parametrize("lookahead", [0, 1])
def test_overlapped_stages_start_the_next_item_before_finishing_one_only_with_lookahead(lookahead):
    from detta_studio.overlap import run_overlapped, run_serial

    def events_of(run, *extra):
        events = []

        def start(item):
            events.append(f"start {item}")
            return item

        def finish(item):
            events.append(f"finish {item}")
            return item

        def items():
            yield from range(4)

        written = []
        run(items, start, finish, written.append, *extra)
        assert written == [0, 1, 2, 3]
        return events

    in_turn = [event for item in range(4) for event in (f"start {item}", f"finish {item}")]
    assert events_of(run_serial) == in_turn
    expected = in_turn if lookahead == 0 else (["start 0"] + [event for item in range(3) for event in
                                                                (f"start {item + 1}", f"finish {item}")] + ["finish 3"])
    assert events_of(run_overlapped, lookahead) == expected


def test_a_pipelined_run_gives_its_modules_one_thread_each_unless_told_otherwise():
    from detta_studio.pipeline import module_options

    assert module_options("biternion", {}, None) == {} and module_options("biternion", {}, 1) == {}
    assert module_options("biternion", {}, 2) == {"threads": 1}
    assert module_options("biternion", {"threads": 2}, 2) == {"threads": 2}  # the run's own options win
    assert module_options("blazepose", {"max_batch": 2}, 2) == {"max_batch": 2}
    assert module_options("mediapipe", {}, 2) == {}


def test_a_pipelined_run_has_workers_instances_of_each_module(tiny_scene):
    from detta_studio.analyze.sharded import ShardedModule
    from detta_studio.pipeline import build_stages

    config = PipelineConfig(tracker="gt", skeleton_options={"max_batch": 2})
    with Recording(tiny_scene) as recording:
        serial, pipelined = build_stages(config, recording), build_stages(config, recording, 3)

    def head_threads(head):  # intra-op threads of the head's runtime for calls of several crops (ONNX Runtime: 0 = its own)
        return head._openvino.threads if head.backend == "openvino" else head._session.get_session_options().intra_op_num_threads

    assert not isinstance(serial.head, ShardedModule) and serial.head.config.threads is None
    assert head_threads(serial.head) >= 1 if serial.head.backend == "openvino" else head_threads(serial.head) == 0
    for module in (pipelined.head, pipelined.skeleton):
        assert isinstance(module, ShardedModule) and len(module.replicas) == 3
    assert all(head_threads(replica) == 1 for replica in pipelined.head.replicas)
    assert all(replica.config.max_batch == 2 for replica in pipelined.skeleton.replicas)


class FailingSink:
    """A sink that raises (or interrupts the main thread, like Ctrl-C) at one frame."""

    def __init__(self, at: int, interrupt: bool = False):
        self.at, self.interrupt, self.written = at, interrupt, 0

    def write(self, result):
        if result.frame.index == self.at:
            if self.interrupt:
                import _thread

                _thread.interrupt_main()
                return
            raise DettaError(f"sink failed at frame {self.at}")
        self.written += 1


def _detta_threads():
    import threading

    return [t.name for t in threading.enumerate() if t.name.startswith("detta-")]


@pytest.mark.parametrize("workers", [None, 2])
def test_an_error_in_a_sink_stops_the_run_and_leaves_no_thread_behind(tiny_scene, workers):
    config = PipelineConfig(tracker="gt", head="none", skeleton="none")
    sink = FailingSink(at=5)
    with Recording(tiny_scene) as recording, pytest.raises(DettaError, match="sink failed at frame 5"):
        run_pipeline(recording, config, [sink], progress=False, workers=workers)
    assert sink.written == 5 and _detta_threads() == []


def test_an_error_in_the_source_stage_reaches_the_caller(tiny_scene):
    from detta_studio.pipeline import Stages

    class BrokenDetector:
        def detect(self, frame):
            if frame.index == 3:
                raise DettaError("detector broke at frame 3")
            return Detections.empty("broken")

    from detta_studio.track import make_tracker

    stages = Stages(BrokenDetector(), make_tracker("online"), None, None)
    config = PipelineConfig(detector="broken", head="none", skeleton="none")
    sink = Collect()
    with Recording(tiny_scene) as recording, pytest.raises(DettaError, match="detector broke at frame 3"):
        run_pipeline(recording, config, [sink], progress=False, stages=stages, workers=2)
    written = [r.frame.index for r in sink.results]
    assert written == list(range(len(written))) and len(written) <= 3  # frames in flight are dropped, in order
    assert _detta_threads() == []


@pytest.mark.parametrize("modules", ["none", "both"])
def test_ctrl_c_stops_the_pipelined_run_cleanly(tiny_scene, tmp_path, modules):
    import threading

    from detta_studio.recording.results import McapResultsSink

    config = PipelineConfig(tracker="gt", head="none", skeleton="none") if modules == "none" else PipelineConfig(tracker="gt")
    out = tmp_path / "interrupted.mcap"
    with Recording(tiny_scene) as recording, pytest.raises(KeyboardInterrupt):
        with McapResultsSink(out, recording, config.to_json()) as results:
            run_pipeline(recording, config, [results, FailingSink(at=4, interrupt=True)], progress=False, workers=2)
    assert _detta_threads() == [] and not out.exists()  # nothing half-written
    replicas = [thread for thread in threading.enumerate() if "replica" in thread.name]
    assert not any(_is_analysing(thread) for thread in replicas)  # no module instance is left mid-frame


def _is_analysing(thread):
    """Whether ``thread`` is inside a module's analyze() right now (its Python stack)."""
    import sys

    frame = sys._current_frames().get(thread.ident)
    while frame is not None:
        if frame.f_code.co_name == "analyze":
            return True
        frame = frame.f_back
    return False


def test_detta_run_chooses_serial_or_pipelined(tiny_scene, tmp_path):
    out = tmp_path / "r.mcap"
    assert main(["run", str(tiny_scene), "--out", str(out), "--tracker", "gt", "--head", "none", "--skeleton", "none",
                 "--serial", "--no-progress"]) == 0
    serial = _records(out)
    assert main(["run", str(tiny_scene), "--out", str(out), "--tracker", "gt", "--head", "none", "--skeleton", "none",
                 "--workers", "1", "--no-progress"]) == 0
    assert _records(out) == serial
    assert main(["run", str(tiny_scene), "--out", str(out), "--tracker", "gt", "--workers", "0"]) == 2
    with pytest.raises(SystemExit) as refused:  # argparse: the two flags exclude each other
        main(["run", str(tiny_scene), "--out", str(out), "--tracker", "gt", "--workers", "2", "--serial"])
    assert refused.value.code == 2


class SettingsSink:
    """A sink that notes the GIL switch interval and OpenCV's thread count it runs under."""

    def __init__(self):
        self.seen = set()

    def write(self, result):
        import sys

        import cv2

        self.seen.add((sys.getswitchinterval(), cv2.getNumThreads()))


def test_a_pipelined_run_switches_the_gil_often_and_opencv_to_one_thread_and_restores_both(tiny_scene):
    import sys

    import cv2

    from detta_studio.overlap import SWITCH_INTERVAL_S

    before = (sys.getswitchinterval(), cv2.getNumThreads())
    config = PipelineConfig(tracker="gt", head="none", skeleton="none")
    with Recording(tiny_scene) as recording:
        serial, pipelined = SettingsSink(), SettingsSink()
        run_pipeline(recording, config, [serial], progress=False, frames=(0, 3))
        run_pipeline(recording, config, [pipelined], progress=False, frames=(0, 3), workers=2)
    assert serial.seen == {before} and pipelined.seen == {(SWITCH_INTERVAL_S, 1)} and before != (SWITCH_INTERVAL_S, 1)
    assert (sys.getswitchinterval(), cv2.getNumThreads()) == before


class BrokenHead:
    """A head module instance that fails on one frame."""

    attribute, name = "head", "head.broken"

    def __init__(self, at):
        from detta_studio.analyze import AnalysisCost

        self.at, self.cost, self.last_skipped = at, AnalysisCost(), {}

    def analyze(self, frame, tracks):
        from detta_studio.types import HeadOrientation

        if frame.index == self.at:
            raise DettaError(f"head module broke at frame {self.at}")
        return HeadOrientation(tracks.ids, np.zeros(len(tracks)), np.ones(len(tracks)))


def test_an_error_in_one_module_instance_stops_the_pipelined_run_in_order(tiny_scene):
    from detta_studio.analyze.sharded import ShardedModule
    from detta_studio.pipeline import Stages

    config = PipelineConfig(tracker="gt", skeleton="none")
    stages = Stages(None, None, ShardedModule([BrokenHead(at=6), BrokenHead(at=6)]), None)  # whichever takes frame 6
    sink = Collect()
    with Recording(tiny_scene) as recording, pytest.raises(DettaError, match="head module broke at frame 6"):
        run_pipeline(recording, config, [sink], progress=False, stages=stages, workers=2)
    assert [r.frame.index for r in sink.results] == list(range(len(sink.results))) and len(sink.results) <= 6
    assert _detta_threads() == []


def test_a_pipelined_run_decodes_frames_in_its_source_thread_not_on_the_readers_threads(tiny_scene):
    import threading

    class Threads:
        def __init__(self):
            self.names = set()

        def write(self, result):
            self.names |= {thread.name for thread in threading.enumerate()}

    config = PipelineConfig(tracker="gt", head="none", skeleton="none")
    seen = {}
    with Recording(tiny_scene) as recording:
        for name, workers in (("serial", None), ("pipelined", 2)):
            sink = Threads()
            run_pipeline(recording, config, [sink], progress=False, frames=(0, 10), workers=workers)
            seen[name] = {thread.split("_")[0] for thread in sink.names}
    assert "detta-decode" in seen["serial"]  # the reader's own threads decode ahead of a serial run
    assert "detta-source" in seen["pipelined"] and "detta-decode" not in seen["pipelined"]
