"""Frame i is the i-th image message of the camera channel, whatever the timestamps; chunks are CRC-checked."""

from __future__ import annotations

import subprocess
import sys

import cv2
import numpy as np
import pytest

from detta_studio.errors import DettaError
from detta_studio.recording import channels
from detta_studio.recording.reader import Recording
from detta_studio.recording.writer import McapWriter

FRAMES = 14


def _level(rgb: np.ndarray) -> int:
    """The frame number a test image encodes (its grey level / 10)."""
    return int(round(float(rgb.mean()) / 10))


@pytest.fixture(scope="module")
def odd_recording(tmp_path_factory):
    """14 frames whose grey level is 10 × the frame number; frame 10 carries frame 9's timestamp and frame 5 is
    logged before frame 4; depth rides along at the same times."""
    times = [i * 40_000_000 for i in range(FRAMES)]
    times[10] = times[9]
    times[5] = times[3] + 1
    path = tmp_path_factory.mktemp("odd") / "odd.mcap"
    with McapWriter(path) as writer:
        for i, t in enumerate(times):
            writer.write_rgb(channels.COLOR, t, np.full((48, 64, 3), 10 * i, np.uint8), quality=95)
            writer.write_depth(channels.DEPTH, t, np.full((48, 64), 1.0 + 0.1 * i, np.float32))
    return path


def test_frames_keep_their_place_whatever_the_timestamps(odd_recording):
    with Recording(odd_recording) as recording:
        assert [_level(recording.frame(i).rgb) for i in range(FRAMES)] == list(range(FRAMES))
        assert [(f.index, _level(f.rgb)) for f in recording.frames(8, 12)] == [(i, i) for i in range(8, 12)]
        assert [_level(f.rgb) for f in recording.frames(prefetch=0)] == list(range(FRAMES))
        assert recording.frame_index_at(int(recording.timestamps_ns[9])) == 9  # the first of the two at that time
        assert [index for index, *_ in recording.image_records(3, 6)] == [3, 4, 5]
        assert recording.timestamp_anomalies() == {"ties": 1, "backwards": 1, "first_tie": 10, "first_backwards": 5}
        assert recording.frame(5).depth[0, 0] == pytest.approx(1.5, abs=1e-3)  # paired by time: frame 5's own depth


def test_info_reports_ties_and_backwards_timestamps(odd_recording):
    shown = subprocess.run([sys.executable, "-m", "detta_studio", "info", str(odd_recording)], capture_output=True, text=True, timeout=120)
    assert shown.returncode == 0, shown.stderr
    assert "1 frame(s) logged at the previous frame's time (first: frame 10)" in shown.stdout
    assert "1 logged before the previous frame (first: frame 5)" in shown.stdout


def test_the_annotator_serves_the_nth_image(odd_recording, tmp_path):
    from fastapi.testclient import TestClient

    from annotator.app import AnnotatorConfig, create_app

    app = create_app(AnnotatorConfig(recording=odd_recording, db=tmp_path / "odd.sqlite"))
    try:
        with TestClient(app, base_url="http://127.0.0.1") as client:
            for frame in (4, 5, 9, 10, 11):
                jpeg = client.get(f"/api/frames/{frame}/image").content
                assert _level(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)) == frame
    finally:
        app.state.close()


def test_a_corrupt_chunk_is_named(tmp_path):
    path = tmp_path / "plain.mcap"
    with McapWriter(path, compression="none") as writer:
        for i in range(5):
            writer.write_rgb(channels.COLOR, i * 40_000_000, np.full((48, 64, 3), 10 * i, np.uint8))
    data = bytearray(path.read_bytes())
    middle = len(data) // 3
    data[middle : middle + 64] = bytes(b ^ 0xFF for b in data[middle : middle + 64])
    path.write_bytes(bytes(data))
    with pytest.raises(DettaError, match=r"plain.mcap: chunk at byte \d+ \(messages logged 0\.\.160000000 ns\) is corrupt: CRC mismatch"):
        with Recording(path) as recording:
            list(recording.frames())


def test_content_id_follows_the_frames_not_the_name(tmp_path, odd_recording):
    copy = tmp_path / "renamed.mcap"
    copy.write_bytes(odd_recording.read_bytes())
    with Recording(odd_recording) as a, Recording(copy) as b:
        assert a.content_id == b.content_id and len(a.content_id) == 32
    other = tmp_path / "other.mcap"
    with McapWriter(other) as writer:
        for i in range(FRAMES):
            writer.write_rgb(channels.COLOR, i * 40_000_000, np.full((48, 64, 3), 255 - 10 * i, np.uint8))
    with Recording(other) as c, Recording(odd_recording) as a:
        assert c.content_id != a.content_id


def test_copies_keep_the_frame_order(odd_recording, tmp_path, capsys):
    from detta_studio.cli import main
    from detta_studio.recording.results import McapResultsSink
    from detta_studio.types import Detections, FrameResult, Tracks

    results, with_truth, truth_file = tmp_path / "results.mcap", tmp_path / "with-gt.mcap", tmp_path / "gt.txt"
    with Recording(odd_recording) as recording, McapResultsSink(results, recording, {}) as sink:
        for frame in recording.frames(depth=False):
            sink.write(FrameResult(frame, Detections.empty(), Tracks.empty()))
    truth_file.write_text("5,1,10,10,20,30,1,-1,-1,-1\n6,2,12,10,20,30,1,-1,-1,-1\n")  # 1-based frames 5 and 6
    assert main(["import-gt", str(odd_recording), str(truth_file), "--out", str(with_truth)]) == 0
    for path in (results, with_truth):
        with Recording(path) as copy:
            assert [_level(f.rgb) for f in copy.frames(depth=False)] == list(range(FRAMES))
    with Recording(with_truth) as copy:
        truth = copy.ground_truth()
        assert list(truth[4].tracks.ids) == [1] and list(truth[5].tracks.ids) == [2] and len(truth[3].tracks) == 0
    # the trackers refuse a backwards timestamp with one line
    assert main(["track", str(odd_recording), "--detector", "hog", "--no-progress"]) == 2
    assert "timestamps must not go backwards" in capsys.readouterr().err
