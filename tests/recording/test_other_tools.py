"""Recordings as other tools write them: Foxglove's JSON messages, files without a summary section, unchunked files,
raw encodings beyond 8-bit RGB (16-bit colour, YUV 4:2:2). Each file is written here with the ``mcap`` library."""

from __future__ import annotations

import base64
import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.writer import CompressionType, IndexType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from detta_studio.errors import DettaError
from detta_studio.recording.reader import Recording

FPS = 15
FRAMES = 6


def _grey(i: int) -> np.ndarray:
    """Frame ``i``'s picture: a 48x64 RGB image of grey level 30·(i + 1)."""
    return np.full((48, 64, 3), 30 * (i + 1), np.uint8)


def _time_ns(i: int) -> int:
    return 1_735_000_000_000_000_000 + i * 1_000_000_000 // FPS


def _protobuf_images(path, messages, **writer_options) -> None:
    """Writes (topic, protobuf message, log time) as ``foxglove`` protobuf channels with mcap's own Writer."""
    with open(path, "wb") as stream:
        writer = Writer(stream, **writer_options)
        writer.start(profile="", library="test")
        ids: dict[str, int] = {}
        for topic, message, time_ns in messages:
            if topic not in ids:
                schema = writer.register_schema(message.DESCRIPTOR.full_name, "protobuf",
                                                build_file_descriptor_set(type(message)).SerializeToString())
                ids[topic] = writer.register_channel(topic, "protobuf", schema)
            writer.add_message(ids[topic], time_ns, message.SerializeToString(), time_ns)
        writer.finish()


def _jpeg_frames():
    for i in range(FRAMES):
        data = cv2.imencode(".jpg", _grey(i), [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
        yield "/camera/image", CompressedImage(data=data, format="jpeg"), _time_ns(i)


def _levels(recording: Recording) -> list[int]:
    return [int(round(float(frame.rgb.mean()))) for frame in recording.frames()]


def test_foxglove_json_images_and_calibration(tmp_path):
    """Foxglove's JSON encoding (jsonschema schemas, ``data`` in base64 or as a list), compressed and raw, with a
    calibration."""
    path = tmp_path / "json.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="test")
        compressed = writer.register_channel("/front", "json", writer.register_schema("foxglove.CompressedImage", "jsonschema", b"{}"))
        raw = writer.register_channel("/rear", "json", writer.register_schema("foxglove.RawImage", "jsonschema", b"{}"))
        calibration = writer.register_channel("/front_info", "json",
                                              writer.register_schema("foxglove.CameraCalibration", "jsonschema", b"{}"))
        writer.add_message(calibration, _time_ns(0), json.dumps({"width": 64, "height": 48, "D": [],
                                                                 "K": [50, 0, 32, 0, 50, 24, 0, 0, 1]}).encode(), _time_ns(0))
        for i in range(FRAMES):
            jpeg = cv2.imencode(".jpg", _grey(i), [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
            writer.add_message(compressed, _time_ns(i), json.dumps({"format": "jpeg", "data": base64.b64encode(jpeg).decode()}).encode(), _time_ns(i))
            if i < FRAMES - 1:  # the bytes in base64, or (odd frames) as a list of byte values
                pixels = _grey(i).tobytes()
                data = list(pixels) if i % 2 else base64.b64encode(pixels).decode()
                writer.add_message(raw, _time_ns(i), json.dumps({"width": 64, "height": 48, "encoding": "rgb8", "step": 192,
                                                                 "data": data}).encode(), _time_ns(i))
        writer.finish()
    with Recording(path) as recording:
        assert recording.image_topic == "/front" and recording.calibration_topic == "/front_info"
        assert recording.intrinsics.fx == 50 and (recording.info.width, recording.info.height) == (64, 48)
        assert _levels(recording) == [30 * (i + 1) for i in range(FRAMES)]
    with Recording(path, image_topic="/rear") as recording:
        assert [frame.rgb.tolist() for frame in recording.frames()] == [_grey(i).tolist() for i in range(FRAMES - 1)]


def test_a_foxglove_json_file_followed_as_it_is_written(tmp_path):
    """The real-time source for an MCAP being written decodes JSON images the same way (here read to its end)."""
    from detta_studio.live.sources import McapFollowSource

    path = tmp_path / "json.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream, chunk_size=1024)
        writer.start(profile="", library="test")
        channel = writer.register_channel("/camera", "json", writer.register_schema("foxglove.CompressedImage", "jsonschema", b"{}"))
        for _, message, time_ns in _jpeg_frames():
            body = {"format": "jpeg", "data": base64.b64encode(message.data).decode()}
            writer.add_message(channel, time_ns, json.dumps(body).encode(), time_ns)
        writer.finish()
    source = McapFollowSource(path)
    try:
        frames = list(source.frames())
    finally:
        source.close()
    assert [frame.timestamp_ns for frame in frames] == [_time_ns(i) for i in range(FRAMES)]
    assert [int(round(float(frame.rgb.mean()))) for frame in frames] == [30 * (i + 1) for i in range(FRAMES)]


@pytest.mark.parametrize("chunked", [True, False])
def test_a_file_without_summary_is_read_by_scanning(tmp_path, chunked):
    path = tmp_path / "no-summary.mcap"
    _protobuf_images(path, _jpeg_frames(), use_chunking=chunked, index_types=IndexType.NONE, repeat_channels=False,
                     repeat_schemas=False, use_statistics=False, use_summary_offsets=False)
    with Recording(path) as recording:
        assert len(recording) == FRAMES and recording.info.fps == pytest.approx(FPS)
        assert recording.info.start_ns == _time_ns(0)
        assert _levels(recording) == [30 * (i + 1) for i in range(FRAMES)]


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE])
@pytest.mark.parametrize("chunked", [True, False])
def test_frame_rate_and_span_of_chunked_and_unchunked_files(tmp_path, chunked, compression):
    path = tmp_path / "camera.mcap"
    _protobuf_images(path, _jpeg_frames(), use_chunking=chunked, compression=compression, chunk_size=2048)
    with Recording(path) as recording:
        assert (recording.info.start_ns, recording.info.end_ns) == (_time_ns(0), _time_ns(FRAMES - 1))
        assert recording.info.fps == pytest.approx(FPS)


# (encoding, one pixel as the encoding stores it, the RGB it is): 16-bit colour keeps the high byte; YUV 4:2:2 stores
# two pixels in four bytes, BT.601 video range (U = V = 128 is grey, RGB = 1.164·(Y − 16)).
ENCODED_PIXELS = [
    ("rgb16", np.array([0x1280, 0x3480, 0x5680], "<u2"), [0x12, 0x34, 0x56]),
    ("bgra16", np.array([0x5680, 0x3480, 0x1280, 0xFFFF], "<u2"), [0x12, 0x34, 0x56]),
    ("uyvy", np.array([128, 128, 128, 128], np.uint8), [130, 130, 130]),
    ("yuv422", np.array([128, 128, 128, 128], np.uint8), [130, 130, 130]),
    ("yuyv", np.array([200, 128, 200, 128], np.uint8), [214, 214, 214]),
]


@pytest.mark.parametrize("encoding,stored,rgb", ENCODED_PIXELS, ids=[e[0] for e in ENCODED_PIXELS])
def test_16_bit_colour_and_yuv422_raw_images(tmp_path, encoding, stored, rgb):
    path = tmp_path / f"{encoding}.mcap"
    pixels_per_value_group = 1 if encoding.endswith("16") else 2  # YUV 4:2:2 stores two pixels per group
    data = np.tile(stored, (48, 64 // pixels_per_value_group, 1)).tobytes()
    message = RawImage(width=64, height=48, encoding=encoding, step=len(data) // 48, data=data)
    _protobuf_images(path, [("/camera/image", message, _time_ns(0))])
    with Recording(path) as recording:
        pixels = recording.frame(0).rgb
    assert pixels.shape == (48, 64, 3)
    assert np.abs(pixels.astype(int) - rgb).max() <= 1


def test_yuv422_of_odd_width_is_one_line(tmp_path):
    path = tmp_path / "odd.mcap"
    data = bytes(63 * 2 * 48)
    _protobuf_images(path, [("/camera/image", RawImage(width=63, height=48, encoding="uyvy", step=126, data=data), _time_ns(0))])
    with Recording(path) as recording, pytest.raises(DettaError, match=r"topic /camera/image: .*frame 0.*uyvy image of odd width 63"):
        recording.frame(0)


def test_no_colour_topic_says_what_each_image_topic_is(tmp_path):
    path = tmp_path / "bayer.mcap"
    _protobuf_images(path, [("/camera/bayer", RawImage(width=4, height=2, encoding="bayer_rggb8", step=4, data=bytes(8)), 0),
                            ("/camera/ir", RawImage(width=4, height=2, encoding="mono16", step=8, data=bytes(16)), 0),
                            ("/camera/h264", CompressedVideo(data=bytes(8), format="h264"), 0)])
    shown = subprocess.run([sys.executable, "-m", "detta_studio", "info", str(path)], capture_output=True, text=True, timeout=120)
    assert shown.returncode == 2 and shown.stdout == ""
    assert shown.stderr.count("\n") == 1
    assert "no colour image topic found (image topics: /camera/bayer (encoding 'bayer_rggb8' not supported" in shown.stderr
    assert "/camera/ir (depth, mono16)" in shown.stderr
    assert "/camera/h264 (foxglove.CompressedVideo: video packets are not read" in shown.stderr


def test_detta_import_takes_the_chosen_camera_of_a_foxglove_file(tmp_path):
    """Two cameras, raw and compressed: `detta import --image-topic` makes a recording of one (JPEG bytes copied as
    they are, raw frames encoded once); a topic the file lacks is one line and no output."""
    path = tmp_path / "two-cameras.mcap"
    front = list(_jpeg_frames())
    rear = [("/rear", RawImage(width=64, height=48, encoding="bgr8", step=192, data=np.full((48, 64, 3), 200 - 10 * i, np.uint8).tobytes()),
             _time_ns(2 * i)) for i in range(FRAMES // 2)]
    _protobuf_images(path, sorted(front + rear, key=lambda message: message[2]))
    command = [sys.executable, "-m", "detta_studio", "import", str(path), "--no-progress"]
    for topic, out in (("/rear", tmp_path / "rear.mcap"), (None, tmp_path / "front.mcap")):
        done = subprocess.run([*command, "--out", str(out), *(["--image-topic", topic] if topic else [])],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
    with Recording(tmp_path / "rear.mcap") as recording:
        assert recording.timestamps_ns.tolist() == [_time_ns(2 * i) for i in range(FRAMES // 2)]
        assert _levels(recording) == [200 - 10 * i for i in range(FRAMES // 2)]
    with Recording(tmp_path / "front.mcap") as recording:  # the camera with most frames, its JPEGs unchanged
        assert [bytes(recording.encoded_image(m, s, c)[0]) for _, s, c, m in recording.image_records()] == \
            [message.data for _, message, _ in front]
    wrong = subprocess.run([*command, "--out", str(tmp_path / "x.mcap"), "--image-topic", "/side"], capture_output=True,
                           text=True, timeout=120)
    assert wrong.returncode == 2 and wrong.stderr.count("\n") == 1 and "no image topic '/side'" in wrong.stderr
    assert not (tmp_path / "x.mcap").exists()


def test_detta_import_of_an_empty_camera_topic_writes_nothing(tmp_path):
    path = tmp_path / "empty-camera.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="test")
        schema = writer.register_schema("foxglove.CompressedImage", "protobuf",
                                        build_file_descriptor_set(CompressedImage).SerializeToString())
        writer.register_channel("/side", "protobuf", schema)
        front = writer.register_channel("/front", "protobuf", schema)
        for _, message, time_ns in _jpeg_frames():
            writer.add_message(front, time_ns, message.SerializeToString(), time_ns)
        writer.finish()
    done = subprocess.run([sys.executable, "-m", "detta_studio", "import", str(path), "--image-topic", "/side", "--out",
                           str(tmp_path / "side.mcap"), "--no-progress"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "topic /side holds no messages" in done.stderr
    assert not (tmp_path / "side.mcap").exists()
