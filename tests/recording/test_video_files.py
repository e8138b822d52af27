"""Videos as phones and screen recorders write them (PyAV): a variable frame rate keeps its frame times through
`detta import` and the real-time video source; a display matrix (a phone held upright) gives upright frames."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from detta_studio.live.sources import VideoSource
from detta_studio.recording.importers import import_video
from detta_studio.recording.reader import Recording

av = pytest.importorskip("av", reason="PyAV (installed with supervision, which trackers needs) writes the test videos")

FRAME_TIMES_MS = [0, 33, 100, 133, 233, 333, 366, 466, 500, 600]  # 10, 15 and 30 fps mixed


def _write_video(path, times_ms, width=64, height=48, rotation=None) -> None:
    """An H.264 mp4 with the given presentation times; frame i is a grey level of 20·i, with a white block at the
    top left of its pixels; ``rotation``: a display matrix of that many degrees."""
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=30)
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        stream.time_base = Fraction(1, 1000)
        if rotation is not None:
            stream.set_display_rotation(rotation)
        for i, time_ms in enumerate(times_ms):
            rgb = np.full((height, width, 3), 20 * i, np.uint8)
            rgb[:8, :16] = 255
            frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
            frame.pts, frame.time_base = time_ms, Fraction(1, 1000)
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def test_variable_frame_rate_keeps_its_frame_times(tmp_path):
    video = tmp_path / "vfr.mp4"
    _write_video(video, FRAME_TIMES_MS)
    assert import_video(video, tmp_path / "vfr.mcap", progress=False) == len(FRAME_TIMES_MS)
    with Recording(tmp_path / "vfr.mcap") as recording:
        assert np.abs(recording.timestamps_ns / 1e6 - FRAME_TIMES_MS).max() < 1
        assert recording.info.duration_s == pytest.approx(0.6, abs=1e-3)
    source = VideoSource(str(video))
    try:
        played = [frame.timestamp_ns / 1e6 for frame in source.frames()]
    finally:
        source.close()
    assert np.abs(np.asarray(played) - FRAME_TIMES_MS).max() < 1


def test_a_phone_video_with_a_display_matrix_is_imported_upright(tmp_path):
    video = tmp_path / "phone.mp4"
    _write_video(video, [0, 33, 66], width=64, height=48, rotation=90)
    import_video(video, tmp_path / "phone.mcap", progress=False)
    with Recording(tmp_path / "phone.mcap") as recording:
        assert (recording.info.width, recording.info.height) == (48, 64)
        rgb = recording.frame(0).rgb
    assert rgb.shape == (64, 48, 3)
    assert rgb[-4:, :4].mean() > 200 and rgb[:4, :4].mean() < 100  # the block turned with the picture
