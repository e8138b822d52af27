"""`detta import` of ROS bags written here with rosbags: ROS 1 .bag, ROS 2 .db3 and .mcap (file and bag folder),
raw and compressed colour images, 16-bit depth and CameraInfo → a recording with frames, depth and calibration."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from detta_studio.errors import DettaError
from detta_studio.recording.reader import Recording
from detta_studio.recording.rosbag import import_ros_bag, is_ros_bag
from tests.conftest import gradient_image

pytest.importorskip("rosbags", reason="rosbags is a project dependency (pip install -e .)")

FRAMES = 5
WIDTH, HEIGHT = 64, 48
FIRST_STAMP_NS = 1_700_000_000_000_000_000
PERIOD_NS = 100_000_000
K = [50.0, 0.0, 32.0, 0.0, 52.0, 24.0, 0.0, 0.0, 1.0]


def _messages(typestore, ros1: bool, compressed: bool) -> list[tuple[str, str, int, object]]:
    """(topic, msgtype, bag time ns, message) of FRAMES colour + depth frames and one CameraInfo."""
    types = typestore.types
    Time, Header = types["builtin_interfaces/msg/Time"], types["std_msgs/msg/Header"]

    def header(stamp_ns: int):
        time = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        return Header(seq=0, stamp=time, frame_id="camera") if ros1 else Header(stamp=time, frame_id="camera")

    messages = []
    info_type = types["sensor_msgs/msg/CameraInfo"]
    roi = types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    arrays = {"D": np.zeros(5), "K": np.array(K), "R": np.eye(3).ravel(), "P": np.zeros(12)}
    fields = arrays if ros1 else {k.lower(): v for k, v in arrays.items()}
    info = info_type(header=header(FIRST_STAMP_NS), height=HEIGHT, width=WIDTH, distortion_model="plumb_bob",
                     binning_x=0, binning_y=0, roi=roi, **fields)
    messages.append(("/camera/color/camera_info", info_type.__msgtype__, FIRST_STAMP_NS, info))
    for i in range(FRAMES):
        stamp = FIRST_STAMP_NS + i * PERIOD_NS
        rgb = gradient_image(40 * i, HEIGHT, WIDTH)
        if compressed:
            image_type = types["sensor_msgs/msg/CompressedImage"]
            jpeg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))[1].ravel()
            colour = image_type(header=header(stamp), format="jpeg", data=jpeg)
        else:
            image_type = types["sensor_msgs/msg/Image"]
            colour = image_type(header=header(stamp), height=HEIGHT, width=WIDTH, encoding="rgb8", is_bigendian=0,
                                step=WIDTH * 3, data=rgb.ravel())
        messages.append(("/camera/color/image", image_type.__msgtype__, stamp + 5_000_000, colour))  # received later
        depth_mm = np.full((HEIGHT, WIDTH), 2000 + 100 * i, np.uint16)
        depth_type = types["sensor_msgs/msg/Image"]
        depth = depth_type(header=header(stamp), height=HEIGHT, width=WIDTH, encoding="16UC1", is_bigendian=0,
                           step=WIDTH * 2, data=depth_mm.view(np.uint8).ravel())
        messages.append(("/camera/depth/image", depth_type.__msgtype__, stamp + 6_000_000, depth))
    return messages


def write_ros1_bag(path: Path, compressed: bool = False) -> Path:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS1_NOETIC)
    with Writer(path) as writer:
        connections = {}
        for topic, msgtype, time_ns, message in _messages(typestore, True, compressed):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
            writer.write(connections[topic], time_ns, typestore.serialize_ros1(message, msgtype))
    return path


def write_ros2_bag(folder: Path, storage: str, compressed: bool = False) -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_HUMBLE)
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    with Writer(folder, version=9, storage_plugin=plugin) as writer:
        connections = {}
        for topic, msgtype, time_ns, message in _messages(typestore, False, compressed):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
            writer.write(connections[topic], time_ns, typestore.serialize_cdr(message, msgtype))
    return folder


def _check_recording(path: Path) -> None:
    with Recording(path) as recording:
        assert len(recording) == FRAMES
        assert recording.depth_topic is not None and recording.intrinsics is not None
        assert (recording.intrinsics.fx, recording.intrinsics.fy, recording.intrinsics.cx) == (50.0, 52.0, 32.0)
        assert recording.timestamps_ns.tolist() == [FIRST_STAMP_NS + i * PERIOD_NS for i in range(FRAMES)]  # header stamps
        for frame in recording.frames():
            expected = gradient_image(40 * frame.index, HEIGHT, WIDTH).astype(int)
            assert np.abs(frame.rgb.astype(int) - expected).mean() < 6  # JPEG-encoded once
            assert frame.depth is not None and np.allclose(frame.depth, 2.0 + 0.1 * frame.index)


@pytest.mark.parametrize("compressed", [False, True], ids=["raw", "compressed"])
def test_ros1_bag(tmp_path, compressed):
    bag = write_ros1_bag(tmp_path / "run.bag", compressed)
    assert is_ros_bag(bag)
    assert import_ros_bag(bag, tmp_path / "run.mcap", progress=False) == FRAMES
    _check_recording(tmp_path / "run.mcap")


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_ros2_bag_file_and_folder(tmp_path, storage):
    folder = write_ros2_bag(tmp_path / "bag", storage, compressed=storage == "mcap")
    storage_file = next(p for p in folder.iterdir() if p.suffix in (".db3", ".mcap"))
    for source in (folder, storage_file):
        assert is_ros_bag(source)
        out = tmp_path / f"from-{source.name}.mcap"
        assert import_ros_bag(source, out, progress=False) == FRAMES
        _check_recording(out)


def test_detta_import_reads_a_bag_and_names_a_wrong_topic(tmp_path):
    bag = write_ros1_bag(tmp_path / "run.bag")
    command = [sys.executable, "-m", "detta_studio", "import", str(bag), "--no-progress"]
    done = subprocess.run([*command, "--out", str(tmp_path / "run.mcap")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"({FRAMES} frames)" in done.stdout
    wrong = subprocess.run([*command, "--out", str(tmp_path / "x.mcap"), "--image-topic", "/camera/depth/image"],
                           capture_output=True, text=True, timeout=120)
    assert wrong.returncode == 2
    assert "--image-topic /camera/depth/image: not a colour image topic" in wrong.stderr
    assert not (tmp_path / "x.mcap").exists()


def test_our_own_recordings_are_not_ros_bags_and_a_broken_bag_is_one_error(tmp_path):
    from tests.viz.conftest import write_recording

    assert not is_ros_bag(write_recording(tmp_path / "ours.mcap", frames=2, depth=False))
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 40)
    with pytest.raises(DettaError, match="broken.bag"):
        import_ros_bag(broken, tmp_path / "out.mcap", progress=False)
    assert not (tmp_path / "out.mcap").exists()


def _with_compressed_depth(typestore, ros1: bool) -> list[tuple[str, str, int, object]]:
    """The bag's messages with depth as image_transport's ``compressedDepth`` (a 12-byte header, then a 16-bit PNG)
    on a topic that sorts before the colour topic, as a RealSense driver names them."""
    image_type = typestore.types["sensor_msgs/msg/CompressedImage"]
    messages = []
    for topic, msgtype, time_ns, message in _messages(typestore, ros1, compressed=True):
        if topic == "/camera/depth/image":
            depth_mm = np.frombuffer(bytes(message.data), np.uint16).reshape(HEIGHT, WIDTH)
            data = np.concatenate([np.zeros(12, np.uint8), cv2.imencode(".png", depth_mm)[1].ravel()])
            message = image_type(header=message.header, format="16UC1; compressedDepth png", data=data)
            topic, msgtype = "/camera/aligned_depth_to_color/image_raw/compressedDepth", image_type.__msgtype__
        messages.append((topic, msgtype, time_ns, message))
    return messages


def test_compressed_depth_is_depth_not_the_colour_topic(tmp_path):
    """Import of a ROS 1 bag, and a ROS 2 bag's MCAP file read as a recording: compressedDepth is the depth topic."""
    from rosbags.rosbag1 import Writer as Ros1Writer
    from rosbags.rosbag2 import StoragePlugin, Writer as Ros2Writer
    from rosbags.typesys import Stores, get_typestore

    ros1 = get_typestore(Stores.ROS1_NOETIC)
    with Ros1Writer(tmp_path / "run.bag") as writer:
        connections = {}
        for topic, msgtype, time_ns, message in _with_compressed_depth(ros1, ros1=True):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=ros1)
            writer.write(connections[topic], time_ns, ros1.serialize_ros1(message, msgtype))
    assert import_ros_bag(tmp_path / "run.bag", tmp_path / "run.mcap", progress=False) == FRAMES
    _check_recording(tmp_path / "run.mcap")

    ros2 = get_typestore(Stores.ROS2_HUMBLE)
    with Ros2Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for topic, msgtype, time_ns, message in _with_compressed_depth(ros2, ros1=False):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=ros2)
            writer.write(connections[topic], time_ns, ros2.serialize_cdr(message, msgtype))
    with Recording(next((tmp_path / "bag").glob("*.mcap"))) as recording:
        assert recording.image_topic == "/camera/color/image"
        assert recording.depth_topic == "/camera/aligned_depth_to_color/image_raw/compressedDepth"
        assert all(np.allclose(frame.depth, 2.0 + 0.1 * frame.index) for frame in recording.frames())


def test_a_robot_recording_without_ground_plane_runs_with_hog_by_default(tmp_path):
    """A ROS 2 bag's MCAP with depth and CameraInfo but no ground plane: `detta run` picks `hog` (the depth detector
    needs a ground plane, and refused frame 0)."""
    folder = write_ros2_bag(tmp_path / "bag", "mcap")
    recording = next(folder.glob("*.mcap"))
    done = subprocess.run([sys.executable, "-m", "detta_studio", "run", str(recording), "--out", str(tmp_path / "results.mcap"),
                           "--head", "none", "--skeleton", "none", "--no-progress"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "detector: hog" in done.stdout
    with Recording(tmp_path / "results.mcap") as results:
        assert len(results) == FRAMES


@pytest.mark.parametrize("compressed", [False, True], ids=["raw", "compressed"])
def test_a_ros1_mcap_is_read_as_a_recording(tmp_path, compressed):
    """An MCAP of ROS 1 messages (profile ``ros1``, ``ros1msg`` schemas: what ``mcap convert run.bag`` writes) is read
    directly, with its depth and CameraInfo, and imported by `detta import`."""
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS1_NOETIC)
    path = tmp_path / "converted.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="ros1", library="test")
        ids: dict[str, int] = {}
        for topic, msgtype, _, message in _messages(typestore, True, compressed):
            if topic not in ids:
                schema = writer.register_schema(msgtype.replace("/msg/", "/"), "ros1msg", typestore.generate_msgdef(msgtype)[0].encode())
                ids[topic] = writer.register_channel(topic, "ros1", schema)
            stamp = message.header.stamp
            time_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
            writer.add_message(ids[topic], time_ns, bytes(typestore.serialize_ros1(message, msgtype)), time_ns)
        writer.finish()
    assert not is_ros_bag(path)  # not a rosbag2 file: read by the recording reader
    done = subprocess.run([sys.executable, "-m", "detta_studio", "import", str(path), "--out", str(tmp_path / "run.mcap"),
                           "--no-progress"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    for recording in (path, tmp_path / "run.mcap"):
        _check_recording(recording)
