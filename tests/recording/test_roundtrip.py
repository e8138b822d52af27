"""Every schema the project reads or writes survives a round trip through an MCAP file."""

from __future__ import annotations

import numpy as np
import pytest
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap_ros2.writer import Writer as Ros2Writer

from detta_studio.errors import DettaError
from detta_studio.recording import channels
from detta_studio.recording.reader import Recording
from detta_studio.recording.writer import McapWriter
from detta_studio.types import (
    GroundPlane, GroundTruth, HeadOrientation, Intrinsics, Skeleton, Tracks, TrackState, Detections,
)
from tests.conftest import gradient_image

INTRINSICS = Intrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=64, height=48, distortion=(0.1, -0.01, 0.0, 0.0, 0.0))


def _write_raw(writer: McapWriter, topic: str, t: int, image: np.ndarray, encoding: str) -> None:
    height, width = image.shape[:2]
    data = np.ascontiguousarray(image).tobytes()
    writer.write_protobuf(topic, t, RawImage(width=width, height=height, encoding=encoding, step=len(data) // height, data=data))


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "mono8", "rgba8"])
def test_raw_colour_encodings(tmp_path, encoding):
    path = tmp_path / "raw.mcap"
    rgb = gradient_image(7)
    converted = {
        "rgb8": rgb,
        "bgr8": rgb[:, :, ::-1],
        "mono8": rgb[:, :, 0],
        "rgba8": np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)]),
    }[encoding]
    with McapWriter(path) as writer:
        _write_raw(writer, "/cam/image", 5, converted, encoding)
    frame = Recording(path).frame(0)
    expected = np.repeat(rgb[:, :, :1], 3, axis=2) if encoding == "mono8" else rgb
    np.testing.assert_array_equal(frame.rgb, expected)
    assert frame.timestamp_ns == 5


def test_foxglove_jpeg_png_depth_calibration_and_json(tmp_path):
    path = tmp_path / "all.mcap"
    head = HeadOrientation([3, 4], [0.5, -3.0], [2.0, 1.0], [False, True])
    joints = np.arange(2 * 8 * 2, dtype=float).reshape(2, 8, 2)
    skeleton = Skeleton([3, 4], joints, np.full((2, 8), 0.5), np.eye(2, 8, dtype=bool))
    tracks = Tracks([3, 4], [[1, 2, 10, 20], [5, 6, 7, 8]], [4, 1], [TrackState.CONFIRMED, TrackState.LOST],
                    ground_xy=[[0.5, 3.0], [1.0, 4.0]], ground_velocity=[[0.1, 0.0], [0.0, -0.2]])
    truth = GroundTruth(tracks, visibility=[1.0, 0.4], ignore=[False, True], head=head, skeleton=skeleton,
                        head_size_px=[12.0, np.nan])
    depth = np.linspace(0.5, 6.0, 64 * 48, dtype=np.float32).reshape(48, 64)
    with McapWriter(path) as writer:
        writer.write_metadata(channels.METADATA_RECORDING, {"camera_height_m": 1.25, "pitch_rad": 0.1, "fps": 10})
        writer.write_calibration(channels.CALIBRATION, 0, INTRINSICS)
        for i in range(4):
            t = i * 100_000_000
            if i % 2:
                import cv2
                png = cv2.imencode(".png", cv2.cvtColor(gradient_image(i), cv2.COLOR_RGB2BGR))[1].tobytes()
                writer.write_compressed_image(channels.COLOR, t, png, "png")
            else:
                writer.write_rgb(channels.COLOR, t, gradient_image(i), quality=100)
            writer.write_depth(channels.DEPTH, t + 2_000_000, depth + i, "16UC1" if i < 2 else "32FC1")
            writer.write_json(channels.PUBLIC_DETECTIONS, t, channels.encode_detections(i, t, Detections([[1, 2, 3, 4]], [0.9], "public")))
            writer.write_json(channels.TRACKS, t, channels.encode_tracks(i, t, tracks))
            writer.write_json(channels.HEAD_FILTERED, t, channels.encode_head(i, t, head))
            writer.write_json(channels.SKELETON_FILTERED, t, channels.encode_skeleton(i, t, skeleton))
            for topic, message in channels.encode_ground_truth(i, t, truth).items():
                writer.write_json(topic, t, message)
    recording = Recording(path)
    assert recording.intrinsics == INTRINSICS
    assert recording.ground_plane == GroundPlane(1.25, 0.1)
    assert (recording.image_topic, recording.depth_topic, recording.calibration_topic) == (channels.COLOR, channels.DEPTH, channels.CALIBRATION)
    frames = list(recording.frames())
    assert [f.index for f in frames] == [0, 1, 2, 3]
    np.testing.assert_array_equal(frames[1].rgb, gradient_image(1))  # PNG is lossless
    assert np.abs(frames[0].rgb.astype(int) - gradient_image(0)).max() <= 8  # JPEG at quality 100
    np.testing.assert_allclose(frames[0].depth, depth, atol=0.0006)  # millimetres
    np.testing.assert_allclose(frames[3].depth, depth + 3, atol=1e-6)  # float metres
    assert frames[0].intrinsics == INTRINSICS
    decoded_tracks = channels.decode_tracks(next(recording.json_messages(channels.TRACKS)))
    np.testing.assert_array_equal(decoded_tracks.boxes, tracks.boxes)
    np.testing.assert_array_equal(decoded_tracks.ground_velocity, tracks.ground_velocity)
    np.testing.assert_array_equal(decoded_tracks.state, tracks.state)
    decoded_head = channels.decode_head(next(recording.json_messages(channels.HEAD_FILTERED)))
    np.testing.assert_array_equal(decoded_head.yaw_rad, head.yaw_rad)
    np.testing.assert_array_equal(decoded_head.predicted, head.predicted)
    decoded_skeleton = channels.decode_skeleton(next(recording.json_messages(channels.SKELETON_FILTERED)))
    np.testing.assert_array_equal(decoded_skeleton.joints_px, joints)
    np.testing.assert_array_equal(decoded_skeleton.visible, skeleton.visible)
    detections = recording.detections()
    assert sorted(detections) == [0, 1, 2, 3] and detections[2].scores.tolist() == [0.9]
    truth_back = recording.ground_truth()[3]
    np.testing.assert_array_equal(truth_back.tracks.ids, [3, 4])
    np.testing.assert_array_equal(truth_back.ignore, [False, True])
    np.testing.assert_array_equal(truth_back.head.yaw_rad, head.yaw_rad)
    assert truth_back.head_size_px[0] == 12.0 and np.isnan(truth_back.head_size_px[1])


def test_seek_by_index_and_time_and_depth_tolerance(tmp_path):
    path = tmp_path / "seek.mcap"
    with McapWriter(path) as writer:
        for i in range(10):
            t = 1_000_000_000 + i * 50_000_000
            writer.write_rgb(channels.COLOR, t, gradient_image(20 * i))
            if i != 4:  # frame 4's depth is 30 ms late: outside a 20 ms tolerance
                writer.write_depth(channels.DEPTH, t + 1_000_000, np.full((48, 64), float(i + 1), np.float32))
            else:
                writer.write_depth(channels.DEPTH, t + 30_000_000, np.full((48, 64), 99.0, np.float32))
    recording = Recording(path, depth_tolerance_ns=20_000_000)
    assert recording.info.frame_count == 10 and recording.info.duration_s == pytest.approx(0.45)
    assert recording.frame(7).index == 7 and recording.frame(7).depth[0, 0] == pytest.approx(8.0)
    assert recording.frame_at(1_000_000_000 + 7 * 50_000_000 + 20_000_000).index == 7
    assert recording.frame_at(0).index == 0
    assert recording.frame(4).depth is None
    assert [f.index for f in recording.frames(3, 6)] == [3, 4, 5]
    assert [f.depth is None for f in recording.frames(3, 6, prefetch=0)] == [False, True, False]
    with pytest.raises(DettaError, match="out of range"):
        recording.frame(10)


def _ros2_msgdefs() -> dict[str, str]:
    header = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n" \
             "================================================================================\n" \
             "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
    separator = "================================================================================\n"
    return {
        "sensor_msgs/msg/Image": "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
                                 "uint8 is_bigendian\nuint32 step\nuint8[] data\n" + separator + header,
        "sensor_msgs/msg/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data\n" + separator + header,
        "sensor_msgs/msg/CameraInfo": "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n"
                                      "float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n"
                                      "uint32 binning_y\nsensor_msgs/RegionOfInterest roi\n" + separator +
                                      "MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\n"
                                      "uint32 height\nuint32 width\nbool do_rectify\n" + separator + header,
    }


def test_ros2_image_compressed_depth_and_camera_info(tmp_path):
    import cv2

    path = tmp_path / "ros2.mcap"
    rgb = gradient_image(3)
    depth_mm = np.full((48, 64), 1500, np.uint16)
    with open(path, "wb") as stream:
        writer = Ros2Writer(stream)
        schemas = {name: writer.register_msgdef(name, text) for name, text in _ros2_msgdefs().items()}
        header = {"stamp": {"sec": 1, "nanosec": 0}, "frame_id": "cam"}
        for i in range(3):
            t = 1_000_000_000 + i * 33_000_000
            header = {"stamp": {"sec": 1, "nanosec": i * 33_000_000}, "frame_id": "cam"}
            writer.write_message("/camera/color/image_raw", schemas["sensor_msgs/msg/Image"], {
                "header": header, "height": 48, "width": 64, "encoding": "bgr8", "is_bigendian": 0, "step": 64 * 3,
                "data": rgb[:, :, ::-1].tobytes()}, log_time=t, publish_time=t)
            writer.write_message("/camera/color/compressed", schemas["sensor_msgs/msg/CompressedImage"], {
                "header": header, "format": "jpeg", "data": cv2.imencode(".jpg", rgb[:, :, ::-1])[1].tobytes()}, log_time=t, publish_time=t)
            writer.write_message("/camera/depth/image_raw", schemas["sensor_msgs/msg/Image"], {
                "header": header, "height": 48, "width": 64, "encoding": "16UC1", "is_bigendian": 0, "step": 128,
                "data": depth_mm.tobytes()}, log_time=t, publish_time=t)
            writer.write_message("/camera/color/camera_info", schemas["sensor_msgs/msg/CameraInfo"], {
                "header": header, "height": 48, "width": 64, "distortion_model": "plumb_bob", "d": [0.0] * 5,
                "k": [60.0, 0, 31.5, 0, 61.0, 23.5, 0, 0, 1], "r": [1.0, 0, 0, 0, 1, 0, 0, 0, 1],
                "p": [60.0, 0, 31.5, 0, 0, 61.0, 23.5, 0, 0, 0, 1, 0], "binning_x": 0, "binning_y": 0,
                "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}, log_time=t, publish_time=t)
        writer.finish()
    recording = Recording(path, image_topic="/camera/color/image_raw")
    assert recording.depth_topic == "/camera/depth/image_raw"
    assert recording.calibration_topic == "/camera/color/camera_info"
    assert recording.intrinsics.fx == 60.0 and recording.intrinsics.distortion is None
    frame = recording.frame(2)
    np.testing.assert_array_equal(frame.rgb, rgb)
    np.testing.assert_allclose(frame.depth, 1.5)
    compressed = Recording(path, image_topic="/camera/color/compressed").frame(0)
    assert np.abs(compressed.rgb.astype(int) - rgb).mean() < 4


def test_image_topic_that_is_not_an_image_is_refused(tmp_path):
    path = tmp_path / "json.mcap"
    with McapWriter(path) as writer:
        writer.write_rgb(channels.COLOR, 0, gradient_image(1))
        writer.write_json(channels.DETECTIONS, 0, channels.encode_detections(0, 0, Detections.empty()))
    with pytest.raises(DettaError, match="not an image"):
        Recording(path, image_topic=channels.DETECTIONS)
    with pytest.raises(DettaError, match="no image topic '/nope'"):
        Recording(path, image_topic="/nope")


def test_image_bytes_that_are_not_an_image_name_topic_and_time(tmp_path):
    import cv2

    not_jpeg = tmp_path / "not-jpeg.mcap"
    with McapWriter(not_jpeg) as writer:
        writer.write_compressed_image(channels.COLOR, 7, b"this is not a jpeg", "jpeg")
    with pytest.raises(DettaError, match=r"/camera/color: first image is neither JPEG nor PNG"):
        Recording(not_jpeg)
    corrupt = tmp_path / "corrupt-jpeg.mcap"
    jpeg = cv2.imencode(".jpg", gradient_image(1))[1].tobytes()
    with McapWriter(corrupt) as writer:
        writer.write_compressed_image(channels.COLOR, 7, jpeg[:200] + b"\x00" * 50, "jpeg")  # valid header, no data
    with pytest.raises(DettaError, match=r"/camera/color: message at 7 ns.*does not decode"):
        Recording(corrupt).frame(0)


def test_info_reads_the_summary_without_decoding_images(tmp_path, monkeypatch):
    import cv2

    path = tmp_path / "info.mcap"
    with McapWriter(path) as writer:
        for i in range(5):
            writer.write_rgb(channels.COLOR, i * 10, gradient_image(i))
    monkeypatch.setattr(cv2, "imdecode", lambda *a, **k: pytest.fail("info decoded an image"))
    info = Recording(path).info
    assert (info.frame_count, info.width, info.height, info.start_ns, info.end_ns) == (5, 64, 48, 0, 40)


def test_every_chunk_holds_one_channel(tmp_path):
    """Colour readers never decompress depth: the writer groups each channel's messages into chunks of its own."""
    from mcap.reader import make_reader

    path = tmp_path / "blocks.mcap"
    with McapWriter(path) as writer:
        for i in range(40):
            t = i * 10
            writer.write_rgb(channels.COLOR, t, np.random.default_rng(i).integers(0, 255, (240, 320, 3), np.uint8))
            writer.write_depth(channels.DEPTH, t, np.full((240, 320), 1.0 + i, np.float32))
            writer.write_json(channels.DETECTIONS, t, channels.encode_detections(i, t, Detections.empty()))
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert len(summary.chunk_indexes) > 3
    assert all(len(chunk.message_index_offsets) == 1 for chunk in summary.chunk_indexes)
    recording = Recording(path)
    assert [f.depth[0, 0] for f in recording.frames()] == [1.0 + i for i in range(40)]  # still paired in time order
