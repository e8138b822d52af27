"""Bad input gives one clear line naming the file, a non-zero exit and no half-written output."""

from __future__ import annotations

import subprocess
import sys

import cv2
import numpy as np
import pytest

from detta_studio.errors import DettaError
from detta_studio.recording import channels
from detta_studio.recording.importers import import_any, import_image_folder, import_video
from detta_studio.recording.motchallenge import read_detections, read_ground_truth
from detta_studio.recording.reader import Recording
from detta_studio.recording.writer import McapWriter
from tests.conftest import gradient_image


def _detta(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "detta_studio", *args], capture_output=True, text=True, timeout=120)


@pytest.fixture()
def small_recording(tmp_path):
    path = tmp_path / "small.mcap"
    with McapWriter(path) as writer:
        for i in range(30):
            writer.write_rgb(channels.COLOR, i * 40_000_000, np.random.default_rng(i).integers(0, 255, (120, 160, 3), np.uint8))
    return path


def test_truncated_mcap_is_one_line_and_nonzero(small_recording, tmp_path):
    truncated = tmp_path / "truncated.mcap"
    data = small_recording.read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(DettaError, match=r"truncated\.mcap: not a finished MCAP file \(no closing magic: truncated"):
        Recording(truncated)
    result = _detta("info", str(truncated))
    assert result.returncode != 0
    assert result.stderr.count("\n") == 1 and "truncated.mcap" in result.stderr
    assert "Traceback" not in result.stderr


def test_corrupted_chunk_is_reported_when_frames_are_read(small_recording, tmp_path):
    corrupt = tmp_path / "corrupt.mcap"
    data = bytearray(small_recording.read_bytes())
    middle = len(data) // 3
    data[middle : middle + 4000] = bytes(4000)  # zero a stretch inside the chunk data, keep the summary
    corrupt.write_bytes(bytes(data))
    with pytest.raises(DettaError, match="corrupt.mcap"):
        with Recording(corrupt) as recording:
            for _ in recording.frames():
                pass


def test_not_an_mcap_file(tmp_path):
    text = tmp_path / "notes.mcap"
    text.write_text("hello")
    result = _detta("info", str(text))
    assert result.returncode == 2 and "notes.mcap" in result.stderr and "Traceback" not in result.stderr


def test_missing_file_and_missing_topic(small_recording, tmp_path):
    result = _detta("info", str(tmp_path / "absent.mcap"))
    assert result.returncode == 2 and "absent.mcap: no such file" in result.stderr
    result = _detta("info", str(small_recording), "--image-topic", "/nope")
    assert result.returncode == 2 and "no image topic '/nope'" in result.stderr


def test_image_folder_with_mixed_sizes_writes_nothing(tmp_path):
    folder = tmp_path / "images"
    folder.mkdir()
    for i, size in enumerate([(48, 64), (48, 64), (50, 64)]):
        cv2.imwrite(str(folder / f"{i:03d}.jpg"), gradient_image(i, *size))
    out = tmp_path / "out.mcap"
    with pytest.raises(DettaError, match=r"002.jpg: image is 64x50, earlier images are 64x48"):
        import_image_folder(folder, out, progress=False)
    assert not out.exists() and list(tmp_path.glob("out.mcap*")) == []


def test_unreadable_video_writes_nothing(tmp_path):
    video = tmp_path / "clip.mp4"
    video.write_bytes(b"not a video at all" * 100)
    out = tmp_path / "clip.mcap"
    with pytest.raises(DettaError, match="clip.mp4"):
        import_video(video, out, fps=10, progress=False)
    assert list(tmp_path.glob("clip.mcap*")) == []
    result = _detta("import", str(video), "--out", str(out), "--fps", "10")
    assert result.returncode == 2 and "clip.mp4" in result.stderr and "Traceback" not in result.stderr


def test_video_import_round_trip(tmp_path):
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 12.0, (64, 48))
    for i in range(6):
        writer.write(cv2.cvtColor(gradient_image(30 * i), cv2.COLOR_RGB2BGR))
    writer.release()
    out = tmp_path / "clip.mcap"
    assert import_any(video, out, progress=False) == 6
    recording = Recording(out)
    assert recording.info.frame_count == 6 and recording.info.fps == pytest.approx(12.0)
    assert np.abs(recording.frame(5).rgb.astype(int) - gradient_image(150)).mean() < 10


@pytest.mark.parametrize("line, message", [
    ("1,-1,10,20,abc,40,0.9", ":2: not a comma-separated row"),
    ("1,-1,10,20,30", ":2: expected at least 7 columns"),
    ("0,-1,10,20,30,40,0.9", ":2: frame 0 is not a positive integer"),
    ("1,-1,10,20,0,40,0.9", ":2: box of zero or negative size"),
    ("1,-1,nan,20,30,40,0.9", ":2: non-finite"),
])
def test_malformed_det_txt_names_the_line(tmp_path, line, message):
    det = tmp_path / "det.txt"
    det.write_text("1,-1,1,2,3,4,0.5,-1,-1,-1\n" + line + "\n")
    with pytest.raises(DettaError, match=message):
        read_detections(det)


def test_duplicate_id_in_a_ground_truth_frame(tmp_path):
    gt = tmp_path / "gt.txt"
    gt.write_text("1,3,1,2,3,4,1,-1,-1,-1\r\n1,3,5,6,7,8,1,-1,-1,-1\r\n")
    with pytest.raises(DettaError, match="id 3 appears twice in frame 1"):
        read_ground_truth(gt)


def test_a_video_given_as_a_recording_names_detta_import(tmp_path):
    """`detta run clip.mp4` without --realtime: one line saying it is no MCAP file and how to make one (it was the
    mcap library's 'InvalidMagic' with the file's first bytes)."""
    video = tmp_path / "clip.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (64, 48))
    for i in range(5):
        writer.write(gradient_image(i)[:48, :64, ::-1].copy())
    writer.release()
    result = _detta("run", str(video), "--out", str(tmp_path / "results.mcap"))
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert "clip.mp4: not a readable MCAP file (it does not start as one; `detta import` makes recordings" in result.stderr
    assert "InvalidMagic" not in result.stderr and not (tmp_path / "results.mcap").exists()
