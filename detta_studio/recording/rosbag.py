"""ROS bags → a recording: ROS 1 ``.bag`` files and ROS 2 bags (a ``.db3`` or ``.mcap`` storage file, or a bag
folder with ``metadata.yaml``), read with the pure-Python ``rosbags`` package.

Topics used: one colour image topic (``sensor_msgs/Image`` in a colour encoding, or ``sensor_msgs/CompressedImage``
whose bytes are copied as they are) → ``/camera/color``; one depth topic (``sensor_msgs/Image`` ``16UC1`` mm or
``32FC1`` m, or image_transport's 16UC1 ``compressedDepth``) → ``/camera/depth``; the first ``sensor_msgs/CameraInfo`` → ``/camera/calibration`` (pinhole from
``K``, plumb-bob distortion from ``D``). Without ``--image-topic`` / ``--depth-topic`` the first topic of each kind in
name order is taken. Each message is logged at its header stamp (the bag's receive time where the stamp is 0).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

from detta_studio.errors import DettaError
from detta_studio.progress import progress as progress_bar
from detta_studio.recording import channels
from detta_studio.recording.reader import decode_image, image_kind
from detta_studio.recording.writer import McapWriter
from detta_studio.types import Intrinsics

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ROS2_PROFILE = "ros2"


def is_ros_bag(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a ROS bag: a ``.bag`` or ``.db3`` file, a ROS 2 bag folder (``metadata.yaml``), or an
    ``.mcap`` file whose header names the ``ros2`` profile."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    if path.suffix in (".bag", ".db3"):
        return path.is_file()
    if path.suffix == ".mcap" and path.is_file():
        from mcap.reader import make_reader

        try:
            with open(path, "rb") as stream:
                return make_reader(stream).get_header().profile == ROS2_PROFILE
        except Exception:  # not readable as MCAP: let the other importers say what is wrong
            return False
    return False


def _open(path: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    store = Stores.ROS1_NOETIC if path.suffix == ".bag" else Stores.ROS2_HUMBLE
    return AnyReader([path], default_typestore=get_typestore(store))


def _stamp_ns(message, fallback_ns: int) -> int:
    stamp = getattr(getattr(message, "header", None), "stamp", None)
    if stamp is None:
        return fallback_ns
    seconds = getattr(stamp, "sec", None)
    nanoseconds = getattr(stamp, "nanosec", None)
    if seconds is None:  # ROS 1 time
        seconds, nanoseconds = stamp.sec, stamp.nsec
    stamp_ns = int(seconds) * 1_000_000_000 + int(nanoseconds)
    return stamp_ns if stamp_ns > 0 else fallback_ns


def _first_message(reader, connections) -> object:
    for connection, _, raw in reader.messages(connections=connections):
        return reader.deserialize(raw, connection.msgtype)
    return None


def _choose_topics(reader, source: Path, image_topic: str | None, depth_topic: str | None) -> tuple[str, str | None, str | None]:
    """(colour topic, depth topic or None, CameraInfo topic or None), from the bag's topics and the overrides."""
    by_topic: dict[str, list] = {}
    for connection in reader.connections:
        by_topic.setdefault(connection.topic, []).append(connection)
    kinds: dict[str, str] = {}
    for topic in sorted(by_topic):
        msgtype = by_topic[topic][0].msgtype
        if msgtype in (IMAGE, COMPRESSED_IMAGE):
            first = _first_message(reader, by_topic[topic])
            if first is None:
                kinds[topic] = "no messages"
            else:
                kinds[topic] = {"color": "colour", "depth": "depth"}.get(image_kind(msgtype, first), "other image")
        elif msgtype == CAMERA_INFO:
            kinds[topic] = "calibration"
    listed = ", ".join(f"{t} ({k})" for t, k in kinds.items()) or "none"
    for flag, wanted, kind in (("--image-topic", image_topic, "colour"), ("--depth-topic", depth_topic, "depth")):
        if wanted is not None and kinds.get(wanted) != kind:
            raise DettaError(f"{source}: {flag} {wanted}: not a {kind} image topic of the bag (topics: {listed})")
    colour = image_topic or next((t for t, k in kinds.items() if k == "colour"), None)
    if colour is None:
        raise DettaError(f"{source}: no colour image topic (sensor_msgs/Image or CompressedImage); topics: {listed}")
    depth = depth_topic or next((t for t, k in kinds.items() if k == "depth"), None)
    calibration = next((t for t, k in kinds.items() if k == "calibration"), None)
    return colour, depth, calibration


def _intrinsics(info) -> Intrinsics:
    k = [float(v) for v in info.k] if hasattr(info, "k") else [float(v) for v in info.K]
    d = getattr(info, "d", None)
    if d is None:
        d = getattr(info, "D", ())
    distortion = tuple(float(v) for v in d) or None
    return Intrinsics(k[0], k[4], k[2], k[5], int(info.width), int(info.height), distortion[:5] if distortion else None)


def import_ros_bag(source: str | os.PathLike, out: str | os.PathLike, image_topic: str | None = None,
                   depth_topic: str | None = None, progress: bool = True) -> int:
    """Writes the bag's colour (and depth, calibration) topics into the recording ``out``; returns the number of
    colour frames. DettaError naming the bag for anything it cannot read."""
    from rosbags.highlevel import AnyReaderError

    source = Path(source)
    try:
        reader = _open(source)
        reader.open()
    except (AnyReaderError, FileNotFoundError, ValueError) as error:
        raise DettaError(f"{source}: not a readable ROS bag ({error})") from None
    try:
        colour, depth, calibration = _choose_topics(reader, source, image_topic, depth_topic)
        wanted = [c for c in reader.connections if c.topic in {colour, depth, calibration}]
        total = sum(c.msgcount for c in wanted if c.topic == colour)
        frames = 0
        with McapWriter(out) as writer:
            writer.write_metadata(channels.METADATA_RECORDING, {"source": f"ros bag {source.name}", "image_topic": colour,
                                                                 "depth_topic": depth or "", "calibration_topic": calibration or ""})
            calibrated = False
            for topic, timestamp_ns, message in progress_bar(_messages(reader, wanted, source), desc="import bag",
                                                             total=total, enabled=progress):
                if topic == calibration:
                    if not calibrated:
                        writer.write_calibration(channels.CALIBRATION, timestamp_ns, _intrinsics(message))
                        calibrated = True
                elif topic == colour:
                    if hasattr(message, "format"):  # CompressedImage: the JPEG/PNG bytes as they are
                        fmt = "png" if "png" in message.format.lower() else "jpeg"
                        writer.write_compressed_image(channels.COLOR, timestamp_ns, bytes(message.data), fmt)
                    else:
                        writer.write_rgb(channels.COLOR, timestamp_ns, _decode(source, topic, message))
                    frames += 1
                else:  # depth: raw 16UC1 / 32FC1, or compressedDepth (16UC1)
                    writer.write_depth(channels.DEPTH, timestamp_ns, _decode(source, topic, message),
                                       "32FC1" if getattr(message, "encoding", "") == "32FC1" else "16UC1")
    finally:
        reader.close()
    return frames


def _decode(source: Path, topic: str, message):
    try:
        return decode_image(COMPRESSED_IMAGE if hasattr(message, "format") else IMAGE, message)
    except ValueError as error:
        raise DettaError(f"{source}: topic {topic}: {error}") from None


def _messages(reader, connections, source: Path) -> Iterator[tuple[str, int, object]]:
    """(topic, timestamp ns, decoded message) in the bag's order."""
    from rosbags.highlevel import AnyReaderError

    try:
        for connection, bag_time_ns, raw in reader.messages(connections=connections):
            message = reader.deserialize(raw, connection.msgtype)
            yield connection.topic, _stamp_ns(message, int(bag_time_ns)), message
    except AnyReaderError as error:
        raise DettaError(f"{source}: corrupt ROS bag data ({error})") from None
