"""Reading MCAP recordings: camera frames (RGB, paired depth, calibration) and the project's JSON channels.

Supported image schemas: ``foxglove.CompressedImage``, ``foxglove.RawImage`` (rgb8, bgr8, rgba8, bgra8, mono8, their
16-bit forms rgb16 … bgra16, YUV 4:2:2 uyvy / yuyv, 16UC1 or mono16 depth in mm, 32FC1 depth in m),
``foxglove.CameraCalibration``, in protobuf or JSON, and the ROS 2 ``sensor_msgs/msg/Image``,
``sensor_msgs/msg/CompressedImage`` (JPEG / PNG colour, or image_transport's 16UC1 ``compressedDepth``) and
``sensor_msgs/msg/CameraInfo`` in CDR, and the same three ROS 1 types in ROS 1 serialisation. Topics are discovered
from their schemas and first message; every choice can be overridden. A file written without a summary section (or without its
statistics) is read by scanning it once.

Frame ``i`` is the ``i``-th message of the image channel in the file, whatever the timestamps: two frames logged
at the same time, or a frame logged before its predecessor, keep their places (:meth:`Recording.timestamp_anomalies`
counts such frames, ``detta info`` reports them). Every chunk read is checked against its CRC.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import struct
from collections import Counter, deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any, BinaryIO

import cv2
import numpy as np
from mcap.decoder import DecoderFactory
from mcap.exceptions import McapError
from mcap.reader import SeekingReader, make_reader
from mcap.records import Channel, Message, Schema, Statistics
from mcap.stream_reader import StreamReader
from mcap.summary import Summary
from mcap.writer import MCAP0_MAGIC
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from detta_studio.errors import DettaError
from detta_studio.files import check_input_file
from detta_studio.recording import channels
from detta_studio.recording.chunks import ChunkReader, CorruptChunk
from detta_studio.types import Detections, Frame, GroundPlane, GroundTruth, Intrinsics

CONTENT_ID_FRAMES = 8
"""How many first frames :attr:`Recording.content_id` hashes."""
ROS1_SCHEMAS = {"sensor_msgs/Image", "sensor_msgs/CompressedImage", "sensor_msgs/CameraInfo"}
"""The ROS 1 names (``ros1msg`` schemas, as ``mcap convert`` of a ``.bag`` writes them) of the ROS types read."""
COMPRESSED_IMAGE_SCHEMAS = {"foxglove.CompressedImage", "sensor_msgs/msg/CompressedImage", "sensor_msgs/CompressedImage"}
IMAGE_SCHEMAS = COMPRESSED_IMAGE_SCHEMAS | {"foxglove.RawImage", "sensor_msgs/msg/Image", "sensor_msgs/Image"}
CALIBRATION_SCHEMAS = {"foxglove.CameraCalibration", "sensor_msgs/msg/CameraInfo", "sensor_msgs/CameraInfo"}
YUV422_CONVERSIONS = {"uyvy": cv2.COLOR_YUV2RGB_UYVY, "yuv422": cv2.COLOR_YUV2RGB_UYVY,
                      "yuyv": cv2.COLOR_YUV2RGB_YUYV, "yuv422_yuy2": cv2.COLOR_YUV2RGB_YUYV}
"""YUV 4:2:2 encodings (Foxglove's and ROS's names; ``yuv422`` is UYVY) → their OpenCV conversion to RGB."""
RAW_COLOUR_LAYOUTS = {
    "rgb8": (3, 1), "bgr8": (3, 1), "8UC3": (3, 1), "rgba8": (4, 1), "bgra8": (4, 1), "mono8": (1, 1), "8UC1": (1, 1),
    "rgb16": (3, 2), "bgr16": (3, 2), "rgba16": (4, 2), "bgra16": (4, 2), **{name: (2, 1) for name in YUV422_CONVERSIONS},
}
"""Raw colour encodings → (values per pixel, bytes per value)."""
COLOR_ENCODINGS = set(RAW_COLOUR_LAYOUTS)
DEPTH_ENCODINGS = {"16UC1", "32FC1", "mono16"}


def _json_camera_message(data: bytes) -> SimpleNamespace:
    """A JSON image or calibration message (Foxglove's JSON form: ``data`` in base64, or a list of byte values) → an
    object with the fields as attributes, as the protobuf and ROS 2 decoders give."""
    fields = json.loads(data)
    if not isinstance(fields, dict):
        raise ValueError("the JSON message is not an object")
    if isinstance(fields.get("data"), list):
        fields["data"] = bytes(fields["data"])
    elif "data" in fields:
        fields["data"] = base64.b64decode(fields["data"], validate=True)
    return SimpleNamespace(**fields)


class _JsonDecoderFactory(DecoderFactory):
    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        if message_encoding != "json":
            return None
        if schema is not None and schema.name in IMAGE_SCHEMAS | CALIBRATION_SCHEMAS:
            return _json_camera_message
        return json.loads


class _Ros1DecoderFactory(DecoderFactory):
    """ROS 1 serialised camera messages (:data:`ROS1_SCHEMAS`), decoded with rosbags' ROS 1 types."""

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        if message_encoding != "ros1" or schema is None or schema.name not in ROS1_SCHEMAS:
            return None
        from rosbags.typesys import Stores, get_typestore

        typestore = get_typestore(Stores.ROS1_NOETIC)
        msgtype = schema.name.replace("/", "/msg/")
        return lambda data: typestore.deserialize_ros1(data, msgtype)


def decoder_factories() -> list[DecoderFactory]:
    """The message decoders of recordings: protobuf, ROS 2 CDR, ROS 1 (camera messages), JSON (camera messages as
    objects, others as dicts)."""
    return [ProtobufDecoderFactory(), Ros2DecoderFactory(), _Ros1DecoderFactory(), _JsonDecoderFactory()]


@dataclass(frozen=True)
class ChannelInfo:
    """One channel of a recording, from the file's summary."""

    topic: str
    schema: str
    message_encoding: str
    message_count: int


@dataclass(frozen=True)
class RecordingInfo:
    """What a recording holds, read from its summary (no image is decoded).

    ``duration_s`` spans the first to the last camera frame; ``fps`` is frames per second over that span (or the
    recorded frame rate from metadata when there is one).
    """

    path: str
    channels: list[ChannelInfo]
    image_topic: str
    depth_topic: str | None
    calibration_topic: str | None
    frame_count: int
    start_ns: int
    end_ns: int
    duration_s: float
    fps: float
    width: int
    height: int
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "frames": self.frame_count,
            "width": self.width,
            "height": self.height,
            "duration_s": round(self.duration_s, 6),
            "fps": round(self.fps, 6),
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "image_topic": self.image_topic,
            "depth_topic": self.depth_topic,
            "calibration_topic": self.calibration_topic,
            "channels": [
                {"topic": c.topic, "schema": c.schema, "encoding": c.message_encoding, "messages": c.message_count}
                for c in self.channels
            ],
            "metadata": self.metadata,
        }


def starts_as_mcap(path: str | os.PathLike) -> bool:
    """True when the file begins with MCAP's opening magic."""
    with open(path, "rb") as file:
        return file.read(len(MCAP0_MAGIC)) == MCAP0_MAGIC


def mcap_is_finished(path: str | os.PathLike) -> bool:
    """True when the file ends with MCAP's closing magic (its writer finished it)."""
    size = os.path.getsize(path)
    if size < 2 * len(MCAP0_MAGIC):
        return False
    with open(path, "rb") as file:
        file.seek(size - len(MCAP0_MAGIC))
        return file.read() == MCAP0_MAGIC


def encoded_image_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a JPEG or PNG header, without decoding the image."""
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        width, height = struct.unpack(">II", data[16:24])
        return width, height
    if data[:2] != b"\xff\xd8":
        return None
    position = 2
    while position + 9 < len(data):
        if data[position] != 0xFF:
            return None
        marker = data[position + 1]
        length = struct.unpack(">H", data[position + 2 : position + 4])[0]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            height, width = struct.unpack(">HH", data[position + 5 : position + 9])
            return width, height
        position += 2 + length
    return None


def _decode_raw(width: int, height: int, encoding: str, step: int, data: bytes) -> np.ndarray:
    """Pixels of a raw image message → (H, W, 3) uint8 RGB, or (H, W) float32 metres for depth encodings.
    16-bit colour keeps each channel's high byte; 16-bit data is little-endian."""
    layout = RAW_COLOUR_LAYOUTS.get(encoding) or {"16UC1": (1, 2), "mono16": (1, 2), "32FC1": (1, 4)}.get(encoding)
    if layout is None:
        raise ValueError(f"unsupported image encoding {encoding!r}")
    channel_count, channel_bytes = layout
    if width < 1 or height < 1:
        raise ValueError(f"image of {width}x{height} px (expected at least 1x1)")
    if step < width * channel_count * channel_bytes or step % channel_bytes or len(data) < height * step:
        raise ValueError(f"{encoding} image {width}x{height} needs step >= {width * channel_count * channel_bytes} (a "
                         f"multiple of {channel_bytes}) and {height} rows of it, got step {step} and {len(data)} bytes")
    dtype = {1: np.uint8, 2: "<u2", 4: "<f4"}[channel_bytes]
    rows = np.frombuffer(data, dtype=dtype, count=height * step // channel_bytes).reshape(height, step // channel_bytes)
    pixels = rows[:, : width * channel_count].reshape(height, width, channel_count)
    if encoding in ("16UC1", "mono16"):
        return pixels[:, :, 0].astype(np.float32) / 1000.0
    if encoding == "32FC1":
        return pixels[:, :, 0].astype(np.float32)
    if channel_bytes == 2:
        pixels = (pixels >> 8).astype(np.uint8)
    if encoding in YUV422_CONVERSIONS:
        if width % 2:
            raise ValueError(f"{encoding} image of odd width {width} (YUV 4:2:2 pairs pixels)")
        return cv2.cvtColor(np.ascontiguousarray(pixels), YUV422_CONVERSIONS[encoding])
    if channel_count == 1:
        return np.repeat(pixels, 3, axis=2)
    if encoding.startswith("bgr") or encoding == "8UC3":
        return np.ascontiguousarray(pixels[:, :, 2::-1])
    return np.ascontiguousarray(pixels[:, :, :3])


def decode_compressed(data: bytes) -> np.ndarray:
    """JPEG/PNG bytes → (H, W, 3) uint8 RGB."""
    if not data:
        raise ValueError("empty image data (0 bytes)")
    try:
        rgb = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR_RGB)
    except cv2.error:
        rgb = None
    if rgb is None:
        raise ValueError("the image data does not decode (not a JPEG/PNG, or corrupt)")
    return rgb


def _decode_compressed_depth(fmt: str, data: bytes) -> np.ndarray:
    """image_transport's ``compressedDepth`` (format ``"16UC1; compressedDepth png"``): a 12-byte header, then a
    16-bit PNG of depth in mm → (H, W) float32 metres. Its 32FC1 form (quantised inverse depth) is not read."""
    if not fmt.startswith("16UC1"):
        raise ValueError(f"compressedDepth image of format {fmt!r} (only 16UC1 is read)")
    depth = cv2.imdecode(np.frombuffer(data[12:], np.uint8), cv2.IMREAD_UNCHANGED)
    if depth is None or depth.dtype != np.uint16 or depth.ndim != 2:
        raise ValueError("the compressedDepth data is not a 16-bit PNG after its 12-byte header")
    return depth.astype(np.float32) / 1000.0


def encoding_kind(encoding: str) -> str | None:
    """'color', 'depth' or None (not read) for a raw image encoding."""
    return "depth" if encoding in DEPTH_ENCODINGS else "color" if encoding in COLOR_ENCODINGS else None


def image_kind(schema_name: str, message: Any) -> str | None:
    """'color', 'depth' or None (not read) of a decoded image message: compressed images are colour except
    image_transport's ``compressedDepth``; raw images by their encoding."""
    if "Compressed" in schema_name:
        return "depth" if "compresseddepth" in str(message.format).lower() else "color"
    return encoding_kind(message.encoding)


def decode_image(schema_name: str, message: Any) -> np.ndarray:
    """A decoded image message (protobuf, ROS 2 or ROS 1, JSON) → RGB (H, W, 3) uint8 or depth (H, W) float32 metres."""
    if schema_name in COMPRESSED_IMAGE_SCHEMAS:
        if "compresseddepth" in str(message.format).lower():
            return _decode_compressed_depth(str(message.format), bytes(message.data))
        return decode_compressed(bytes(message.data))
    if schema_name in IMAGE_SCHEMAS:
        return _decode_raw(message.width, message.height, message.encoding, message.step, bytes(message.data))
    raise ValueError(f"schema {schema_name!r} is not an image")


def decode_calibration(schema_name: str, message: Any) -> Intrinsics:
    """A CameraCalibration / CameraInfo message → :class:`Intrinsics` (``K``, ``D`` in Foxglove's and ROS 1's
    fields, ``k``, ``d`` in ROS 2's)."""
    ros2 = schema_name == "sensor_msgs/msg/CameraInfo"
    k = list(message.k if ros2 else message.K)
    d = list(message.d if ros2 else message.D)
    if len(k) != 9 or k[0] <= 0 or k[4] <= 0:
        raise ValueError(f"camera matrix K {k} is not a valid 3x3 intrinsic matrix")
    distortion = tuple(float(v) for v in d) if any(d) else None
    return Intrinsics(float(k[0]), float(k[4]), float(k[2]), float(k[5]), int(message.width), int(message.height), distortion)


def _scanned_summary(stream: BinaryIO) -> Summary:
    """A summary made by reading every record, for a file written without one: its schemas, channels and message
    counts and times, and no chunk indexes (its messages are then read in one pass, as an unchunked file's)."""
    summary = Summary()
    counts: Counter[int] = Counter()
    times: list[int] = []
    stream.seek(0)
    for record in StreamReader(stream, validate_crcs=True).records:
        if isinstance(record, Schema):
            summary.schemas[record.id] = record
        elif isinstance(record, Channel):
            summary.channels[record.id] = record
        elif isinstance(record, Message):
            counts[record.channel_id] += 1
            times.append(record.log_time)
    stream.seek(0)
    summary.statistics = Statistics(
        attachment_count=0, channel_count=len(summary.channels), channel_message_counts=dict(counts), chunk_count=0,
        message_count=len(times), message_end_time=max(times, default=0), message_start_time=min(times, default=0),
        metadata_count=0, schema_count=len(summary.schemas))
    return summary


class _MessageTable:
    """Where the messages of one channel lie, in file order: (n,) int64 ``log_times``, and per message the chunk
    (index into ``chunks``) and the offset in its decompressed records, or (unchunked files) the record itself."""

    def __init__(self, log_times: list[int], chunk_numbers: list[int], offsets: list[int], chunks: list, records: list | None) -> None:
        self.log_times = np.asarray(log_times, dtype=np.int64)
        self._chunk_numbers = chunk_numbers
        self._offsets = offsets
        self._chunks = chunks
        self._records = records
        self._order = np.argsort(self.log_times, kind="stable")  # frame order among equal times
        self._sorted_times = self.log_times[self._order]

    @classmethod
    def from_chunks(cls, reader: ChunkReader, summary, channel_id: int) -> _MessageTable:
        chunks = sorted((c for c in summary.chunk_indexes if channel_id in c.message_index_offsets or not c.message_index_offsets),
                        key=lambda c: c.chunk_start_offset)
        times, numbers, offsets = [], [], []
        for number, chunk in enumerate(chunks):
            for log_time, offset in reader.message_index(chunk, channel_id):
                times.append(log_time)
                numbers.append(number)
                offsets.append(offset)
        return cls(times, numbers, offsets, chunks, None)

    @classmethod
    def from_records(cls, records: Iterator[tuple]) -> _MessageTable:
        kept = list(records)
        return cls([r[2].log_time for r in kept], [], [], [], kept)

    def __len__(self) -> int:
        return len(self.log_times)

    def record(self, reader: ChunkReader, index: int) -> tuple:
        """(schema, channel, message) of message ``index``."""
        if self._records is not None:
            return self._records[index]
        return reader.message_at(self._chunks[self._chunk_numbers[index]], self._offsets[index])

    def nearest(self, time_ns: int, tolerance_ns: int | None) -> int | None:
        """Index of the message nearest in log time to ``time_ns`` (None when farther than ``tolerance_ns``)."""
        if len(self) == 0:
            return None
        position = int(np.searchsorted(self._sorted_times, time_ns))
        candidates = [p for p in (position - 1, position) if 0 <= p < len(self)]
        best = min(candidates, key=lambda p: (abs(int(self._sorted_times[p]) - time_ns), p))
        if tolerance_ns is not None and abs(int(self._sorted_times[best]) - time_ns) > tolerance_ns:
            return None
        return int(self._order[best])

    def exactly_at(self, time_ns: int) -> int:
        """Index of the first message (in file order) logged at ``time_ns``, or -1."""
        position = int(np.searchsorted(self._sorted_times, time_ns))
        if position < len(self) and self._sorted_times[position] == time_ns:
            return int(self._order[position])
        return -1


class Recording:
    """An MCAP recording opened for reading frames and channels.

    ``image_topic`` / ``depth_topic`` / ``calibration_topic`` override discovery; ``depth_topic=""`` ignores depth.
    Depth is paired with each RGB frame by nearest timestamp within ``depth_tolerance_ns``.
    Raises :class:`DettaError` naming the file for anything unreadable.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        image_topic: str | None = None,
        depth_topic: str | None = None,
        calibration_topic: str | None = None,
        depth_tolerance_ns: int = 20_000_000,
    ) -> None:
        self.path = Path(path)
        self.depth_tolerance_ns = int(depth_tolerance_ns)
        if check_input_file(self.path, "recording (MCAP file)").stat().st_size == 0:
            raise DettaError(f"{self.path}: is empty (0 bytes), not an MCAP file")
        if not starts_as_mcap(self.path):
            raise DettaError(f"{self.path}: not a readable MCAP file (it does not start as one; `detta import` makes "
                             "recordings of videos, image folders, MOTChallenge sequences and ROS bags)")
        if not mcap_is_finished(self.path):
            raise DettaError(f"{self.path}: not a finished MCAP file (no closing magic: truncated, or still being written)")
        self._stream = open(self.path, "rb")
        try:
            self._reader: SeekingReader = make_reader(self._stream, validate_crcs=True)  # type: ignore[assignment]
            summary = self._reader.get_summary()
        except (McapError, struct.error, ValueError, EOFError, OSError) as error:
            self._stream.close()
            raise DettaError(f"{self.path}: not a readable MCAP file ({type(error).__name__}: {error})") from None
        if summary is None or summary.statistics is None:
            try:
                summary = _scanned_summary(self._stream)
            except (McapError, struct.error, ValueError, EOFError, OSError) as error:
                self._stream.close()
                raise DettaError(f"{self.path}: not a readable MCAP file ({type(error).__name__}: {error})") from None
        self._summary = summary
        self._chunks = ChunkReader(self._stream, summary)
        self._decoder_factories = decoder_factories()
        self._decoders: dict[int, Callable[[bytes], Any]] = {}
        self._channels_by_topic = {c.topic: c for c in summary.channels.values()}
        self._image_index: _MessageTable | None = None
        self._content_id: str | None = None
        self._depth_index: _MessageTable | None = None
        try:
            self._metadata = {m.name: dict(m.metadata) for m in self._reader.iter_metadata()}
            self.image_topic, self.depth_topic, self.calibration_topic = self._discover(image_topic, depth_topic, calibration_topic)
            self.intrinsics = self._read_intrinsics()
        except DettaError:
            self._stream.close()
            raise
        except (McapError, struct.error, ValueError, EOFError, OSError) as error:
            self._stream.close()
            raise DettaError(f"{self.path}: corrupt MCAP data ({type(error).__name__}: {error})") from None
        self.ground_plane = self._read_ground_plane()
        self.info = self._read_info()

    # -- discovery ----------------------------------------------------------------------------------------------
    def _schema_name(self, topic: str) -> str:
        channel = self._channels_by_topic[topic]
        schema = self._summary.schemas.get(channel.schema_id)
        return schema.name if schema else ""

    def _count(self, topic: str) -> int:
        channel = self._channels_by_topic[topic]
        return int(self._summary.statistics.channel_message_counts.get(channel.id, 0))

    def _decoder(self, schema: Schema | None, channel: Channel) -> Callable[[bytes], Any]:
        decoder = self._decoders.get(channel.id)
        if decoder is None:
            for factory in self._decoder_factories:
                decoder = factory.decoder_for(channel.message_encoding, schema)
                if decoder is not None:
                    break
            else:
                raise DettaError(f"{self.path}: topic {channel.topic}: no decoder for encoding {channel.message_encoding!r}")
            self._decoders[channel.id] = decoder
        return decoder

    def _decode(self, schema: Schema | None, channel: Channel, message: Message) -> Any:
        try:
            return self._decoder(schema, channel)(message.data)
        except DettaError:
            raise
        except Exception as error:  # decoders raise many types on bad bytes
            raise DettaError(
                f"{self.path}: topic {channel.topic}: message at {message.log_time} ns does not decode ({error})"
            ) from None

    def _first_message(self, topic: str) -> Any:
        for schema, channel, message in self.raw_messages([topic]):
            return self._decode(schema, channel, message)
        return None

    def _image_kind(self, topic: str) -> str | None:
        """'color', 'depth' or None (not an image topic, or empty)."""
        schema = self._schema_name(topic)
        if schema not in IMAGE_SCHEMAS or self._count(topic) == 0:
            return None
        encoding = self._channels_by_topic[topic].metadata.get("encoding")  # written by this project's writer
        if encoding and "Compressed" not in schema:
            return encoding_kind(encoding)
        return image_kind(schema, self._first_message(topic))

    def _raw_encoding(self, topic: str) -> str:
        """The pixel encoding of a raw image topic (from its channel metadata, else its first message)."""
        return self._channels_by_topic[topic].metadata.get("encoding") or self._first_message(topic).encoding

    def _no_colour_topic(self, kinds: dict[str, str | None]) -> DettaError:
        """The error for a file without a colour image topic, saying what each image topic is."""
        def described(topic: str) -> str:
            if not self._count(topic):
                return "no messages"
            if kinds[topic] == "depth":
                return "depth" if "Compressed" in self._schema_name(topic) else f"depth, {self._raw_encoding(topic)}"
            return f"encoding {self._raw_encoding(topic)!r} not supported (supported: {', '.join(sorted(COLOR_ENCODINGS))})"

        images = [f"{t} ({described(t)})" for t in kinds if self._schema_name(t) in IMAGE_SCHEMAS]
        images += [f"{t} (foxglove.CompressedVideo: video packets are not read; record or export images)"
                   for t in kinds if self._schema_name(t) == "foxglove.CompressedVideo"]
        return DettaError(f"{self.path}: no colour image topic found (image topics: {'; '.join(images) or 'none'}; "
                          f"all topics: {', '.join(kinds) or 'none'})")

    def _discover(self, image_topic: str | None, depth_topic: str | None, calibration_topic: str | None) -> tuple[str, str | None, str | None]:
        topics = sorted(self._channels_by_topic)
        for name, topic in (("image", image_topic), ("depth", depth_topic), ("calibration", calibration_topic)):
            if topic and topic not in self._channels_by_topic:
                raise DettaError(f"{self.path}: no {name} topic {topic!r} (topics: {', '.join(topics)})")
        if image_topic:
            if self._schema_name(image_topic) not in IMAGE_SCHEMAS:
                raise DettaError(f"{self.path}: topic {image_topic} has schema {self._schema_name(image_topic)!r}, not an image")
        kinds = {topic: self._image_kind(topic) for topic in topics}
        if not image_topic:
            colors = [t for t in topics if kinds.get(t) == "color"]
            if not colors:
                raise self._no_colour_topic(kinds)
            # Prefer the topic with most frames, then a name that says colour.
            colors.sort(key=lambda t: (-self._count(t), not any(w in t.lower() for w in ("color", "rgb")), t))
            image_topic = colors[0]
        if depth_topic is None:
            depths = sorted((t for t in topics if kinds.get(t) == "depth"), key=lambda t: (-self._count(t), t))
            depth_topic = depths[0] if depths else None
        elif depth_topic == "":
            depth_topic = None
        elif self._image_kind(depth_topic) != "depth":
            raise DettaError(f"{self.path}: topic {depth_topic} is not a depth image (16UC1 or 32FC1)")
        if not calibration_topic:
            calibrations = [t for t in topics if self._schema_name(t) in CALIBRATION_SCHEMAS]
            prefix = image_topic.rsplit("/", 1)[0]
            calibrations.sort(key=lambda t: (not t.startswith(prefix), t))
            calibration_topic = calibrations[0] if calibrations else None
        elif self._schema_name(calibration_topic) not in CALIBRATION_SCHEMAS:
            raise DettaError(f"{self.path}: topic {calibration_topic} is not a camera calibration")
        return image_topic, depth_topic, calibration_topic

    def _read_intrinsics(self) -> Intrinsics | None:
        if not self.calibration_topic:
            return None
        message = self._first_message(self.calibration_topic)
        try:
            return decode_calibration(self._schema_name(self.calibration_topic), message)
        except ValueError as error:
            raise DettaError(f"{self.path}: topic {self.calibration_topic}: {error}") from None

    def _read_ground_plane(self) -> GroundPlane | None:
        meta = self._metadata.get(channels.METADATA_RECORDING, {})
        if "camera_height_m" in meta and "pitch_rad" in meta:
            return GroundPlane(float(meta["camera_height_m"]), float(meta["pitch_rad"]))
        return None

    def _image_size(self) -> tuple[int, int]:
        if self.intrinsics is not None:
            return self.intrinsics.width, self.intrinsics.height
        schema = self._schema_name(self.image_topic)
        message = self._first_message(self.image_topic)
        if "Compressed" in schema:
            size = encoded_image_size(bytes(message.data[:65536]))
            if size is None:
                raise DettaError(f"{self.path}: topic {self.image_topic}: first image is neither JPEG nor PNG")
        else:
            size = int(message.width), int(message.height)
        if size[0] < 1 or size[1] < 1:
            raise DettaError(f"{self.path}: topic {self.image_topic}: first image is {size[0]}x{size[1]} px")
        return size

    def _frame_time_span(self) -> tuple[int, int]:
        """Log times of the earliest and latest camera frame (of a chunked file, read only from the first and last
        chunks holding frames)."""
        if not self._summary.chunk_indexes:  # mcap's reverse iteration does not reverse an unchunked file
            times = self._images().log_times
            return int(times.min()), int(times.max())
        first = next(self.raw_messages([self.image_topic]))[2].log_time
        last = self._chunks.last_log_time(self.image_topic)
        if last is None:
            last = next(self._reader.iter_messages(topics=[self.image_topic], reverse=True))[2].log_time
        return int(first), int(last)

    def _read_info(self) -> RecordingInfo:
        frame_count = self._count(self.image_topic)
        starts = [i.message_start_time for i in self._summary.chunk_indexes]
        start_ns = int(min(starts)) if starts else int(self._summary.statistics.message_start_time)
        end_ns = int(self._summary.statistics.message_end_time)
        if frame_count:
            start_ns, end_ns = self._frame_time_span()
        duration_s = (end_ns - start_ns) / 1e9
        fps = (frame_count - 1) / duration_s if frame_count > 1 and duration_s > 0 else 0.0
        recorded_fps = self._metadata.get(channels.METADATA_RECORDING, {}).get("fps")
        if recorded_fps:
            fps = float(recorded_fps)
        width, height = self._image_size() if frame_count else (0, 0)
        infos = [
            ChannelInfo(c.topic, self._schema_name(c.topic), c.message_encoding, self._count(c.topic))
            for c in sorted(self._summary.channels.values(), key=lambda c: c.topic)
        ]
        return RecordingInfo(
            str(self.path), infos, self.image_topic, self.depth_topic, self.calibration_topic, frame_count,
            start_ns, end_ns, duration_s, fps, width, height, self._metadata,
        )

    # -- frames -------------------------------------------------------------------------------------------------
    @property
    def metadata(self) -> dict[str, dict[str, str]]:
        """MCAP metadata records by name."""
        return self._metadata

    @property
    def topics(self) -> list[str]:
        return sorted(self._channels_by_topic)

    @property
    def timestamps_ns(self) -> np.ndarray:
        """(frames,) int64 log times of the camera frames, in frame order (from the chunks' message indexes; no
        image is decompressed or decoded). Not necessarily increasing: see :meth:`timestamp_anomalies`."""
        return self._images().log_times

    @property
    def content_id(self) -> str:
        """What identifies this recording by content, whatever its file name: 32 hex digits of the SHA-256 of the
        first :data:`CONTENT_ID_FRAMES` image messages' log times and bytes. A results MCAP copies those messages
        unchanged, so its own content id is its source's."""
        if self._content_id is None:
            digest = hashlib.sha256()
            for _, _, _, message in self.image_records(0, CONTENT_ID_FRAMES):
                digest.update(int(message.log_time).to_bytes(8, "little"))
                digest.update(len(message.data).to_bytes(8, "little"))
                digest.update(message.data)
            self._content_id = digest.hexdigest()[:32]
        return self._content_id

    def timestamp_anomalies(self) -> dict[str, Any]:
        """Frames whose log time is not after the previous frame's: ``{"ties": n, "backwards": n, "first_tie":
        frame or None, "first_backwards": frame or None}`` (frame indexing ignores them either way)."""
        steps = np.diff(self.timestamps_ns)
        ties, backwards = np.flatnonzero(steps == 0) + 1, np.flatnonzero(steps < 0) + 1
        return {"ties": int(len(ties)), "backwards": int(len(backwards)),
                "first_tie": int(ties[0]) if len(ties) else None, "first_backwards": int(backwards[0]) if len(backwards) else None}

    def timestamp_warning(self) -> str | None:
        """One line describing :meth:`timestamp_anomalies` when there are any (for ``detta info`` and a warning of
        commands that filter over time), else None."""
        found = self.timestamp_anomalies()
        parts = []
        if found["ties"]:
            parts.append(f"{found['ties']} frame(s) logged at the previous frame's time (first: frame {found['first_tie']})")
        if found["backwards"]:
            parts.append(f"{found['backwards']} logged before the previous frame (first: frame {found['first_backwards']})")
        if not parts:
            return None
        return f"{self.path}: {', '.join(parts)}; frames keep their order in the file, rates from timestamps are off"

    def _table(self, topic: str) -> _MessageTable:
        """Where each message of ``topic`` lies, in file order."""
        try:
            if self._summary.chunk_indexes:
                return _MessageTable.from_chunks(self._chunks, self._summary, self._channels_by_topic[topic].id)
            return _MessageTable.from_records(self._reader.iter_messages(topics=[topic], log_time_order=False))
        except CorruptChunk as error:
            raise DettaError(f"{self.path}: {error}") from None
        except (McapError, struct.error, ValueError, EOFError, OSError) as error:
            raise DettaError(f"{self.path}: corrupt MCAP data ({type(error).__name__}: {error})") from None

    def _images(self) -> _MessageTable:
        if self._image_index is None:
            self._image_index = self._table(self.image_topic)
        return self._image_index

    def image_records(self, start: int = 0, stop: int | None = None) -> Iterator[tuple[int, Schema | None, Channel, Message]]:
        """Yields (frame index, schema, channel, message) of frames ``start`` .. ``stop - 1``, undecoded, in frame
        order (the file's order of the image channel, whatever the timestamps)."""
        table = self._images()
        stop = len(table) if stop is None else min(stop, len(table))
        try:
            for index in range(max(start, 0), stop):
                yield (index, *table.record(self._chunks, index))
        except CorruptChunk as error:
            raise DettaError(f"{self.path}: {error}") from None
        except (McapError, struct.error, ValueError, EOFError, OSError) as error:
            raise DettaError(f"{self.path}: corrupt MCAP data ({type(error).__name__}: {error})") from None

    def __len__(self) -> int:
        return self.info.frame_count

    def raw_messages(self, topics: list[str], starting_at: int | None = None, ending_before: int | None = None) -> Iterator[tuple]:
        """Yields undecoded (schema, channel, message) records of ``topics`` in log-time order, in [starting_at, ending_before)."""
        try:
            if self._summary.chunk_indexes:
                yield from self._chunks.messages(topics, starting_at, ending_before)
            else:
                yield from self._reader.iter_messages(topics=topics, starting_at=starting_at, ending_before=ending_before)
        except CorruptChunk as error:
            raise DettaError(f"{self.path}: {error}") from None
        except (McapError, struct.error, ValueError, EOFError, OSError) as error:
            raise DettaError(f"{self.path}: corrupt MCAP data ({type(error).__name__}: {error})") from None

    def _decode_image(self, schema: Schema | None, channel: Channel, message: Message, frame: int | None = None) -> np.ndarray:
        decoded = self._decode(schema, channel, message)
        try:
            return decode_image(schema.name if schema else "", decoded)
        except (ValueError, AttributeError) as error:
            where = f"message at {message.log_time} ns" + (f" (frame {frame})" if frame is not None else "")
            raise DettaError(f"{self.path}: topic {channel.topic}: {where}: {error}") from None

    def frames(self, start: int = 0, stop: int | None = None, depth: bool = True, prefetch: int = 4,
               workers: int = 2) -> Iterator[Frame]:
        """Yields frames ``start``, ``start+1``, … up to (not including) ``stop``, with paired depth if any.

        ``workers`` threads decode up to ``prefetch`` frames ahead of the consumer, in order (image decoding
        releases the GIL, so they overlap with each other and with the consumer's work); ``prefetch=0`` decodes in
        the calling thread.
        """
        records = self.image_records(start, stop)
        if depth and self.depth_topic is not None:
            jobs: Iterator[tuple] = ((index, colour, self._nearest_depth(colour[2].log_time))
                                     for index, *colour in records)
        else:
            jobs = ((index, colour, None) for index, *colour in records)
        if prefetch <= 0:
            yield from (self._decode_frame(*job) for job in jobs)
            return
        with ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="detta-decode") as pool:
            queue: deque = deque()
            for job in jobs:
                queue.append(pool.submit(self._decode_frame, *job))
                if len(queue) > prefetch:
                    yield queue.popleft().result()
            while queue:
                yield queue.popleft().result()

    def _nearest_depth(self, time_ns: int) -> tuple | None:
        """The undecoded depth record nearest in log time to ``time_ns`` within the tolerance, or None."""
        if self._depth_index is None:
            self._depth_index = self._table(self.depth_topic)
        nearest = self._depth_index.nearest(time_ns, self.depth_tolerance_ns)
        if nearest is None:
            return None
        try:
            return self._depth_index.record(self._chunks, nearest)
        except CorruptChunk as error:
            raise DettaError(f"{self.path}: {error}") from None

    def _decode_frame(self, index: int, colour: tuple, depth_record: tuple | None) -> Frame:
        rgb = self._decode_image(*colour, frame=index)
        depth = self._decode_image(*depth_record) if depth_record else None
        if depth is not None and depth.shape != rgb.shape[:2]:
            raise DettaError(f"{self.path}: depth {depth.shape} and colour {rgb.shape[:2]} differ in size at frame {index}")
        return Frame(int(colour[2].log_time), index, rgb, depth, self.intrinsics, self.ground_plane)

    def frame(self, index: int) -> Frame:
        """The frame at a 0-based index."""
        if not 0 <= index < len(self):
            raise DettaError(f"{self.path}: frame {index} out of range (0..{len(self) - 1})")
        return next(self.frames(index, index + 1))

    def frame_at(self, timestamp_ns: int) -> Frame:
        """The frame nearest in time to ``timestamp_ns`` (the first in frame order among equally near ones)."""
        if len(self) == 0:
            raise DettaError(f"{self.path}: no frames")
        return self.frame(self._images().nearest(timestamp_ns, None))

    def frame_index_at(self, timestamp_ns: int) -> int:
        """Index of the (first) frame logged exactly at ``timestamp_ns``, or -1."""
        return self._images().exactly_at(timestamp_ns)

    def raw_images(self) -> Iterator[tuple[int, Schema, Channel, Message]]:
        """Yields (index, schema, channel, message) of every frame without decoding (for copying)."""
        yield from self.image_records()

    def encoded_image(self, message: Message, schema: Schema | None, channel: Channel) -> tuple[bytes, str] | None:
        """(bytes, format) of a compressed image message, e.g. to serve a JPEG as it is; None for raw images."""
        if schema is None or "Compressed" not in schema.name:
            return None
        decoded = self._decode(schema, channel, message)
        return bytes(decoded.data), str(decoded.format)

    # -- JSON channels ------------------------------------------------------------------------------------------
    def has_topic(self, topic: str) -> bool:
        return topic in self._channels_by_topic

    def json_messages(self, topic: str) -> Iterator[dict]:
        """Yields the decoded JSON messages of a channel in log-time order."""
        if topic not in self._channels_by_topic:
            raise DettaError(f"{self.path}: no channel {topic}")
        for schema, channel, message in self.raw_messages([topic]):
            decoded = self._decode(schema, channel, message)
            if not isinstance(decoded, dict) or "frame" not in decoded:
                raise DettaError(f"{self.path}: topic {topic}: message at {message.log_time} ns has no 'frame' field")
            yield decoded

    def by_frame(self, topic: str, decode: Callable[[dict], Any]) -> dict[int, Any]:
        """``{frame: decode(message)}`` of a JSON channel whose messages carry a ``frame`` field; DettaError naming
        the topic and frame for a message ``decode`` rejects."""
        result = {}
        for message in self.json_messages(topic):
            try:
                result[int(message["frame"])] = decode(message)
            except (KeyError, ValueError, TypeError) as error:
                raise DettaError(f"{self.path}: topic {topic}: frame {message.get('frame')}: bad message ({error})") from None
        return result

    def detections(self, topic: str = channels.PUBLIC_DETECTIONS) -> dict[int, Detections]:
        """Detections stored on a channel, by frame index (frames without a message have none)."""
        return self.by_frame(topic, channels.decode_detections)

    def stored_detections(self) -> dict[int, Detections]:
        """The detections an import stored on ``/detta/public_detections`` (what the ``replay`` detector replays);
        DettaError naming the file when it has none."""
        if not self.has_topic(channels.PUBLIC_DETECTIONS):
            raise DettaError(f"{self.path}: no {channels.PUBLIC_DETECTIONS} channel to replay "
                             "(import a MOTChallenge folder with det/det.txt, or choose another detector)")
        return self.detections()

    def geometry(self) -> tuple[Intrinsics, GroundPlane] | None:
        """Intrinsics and ground plane: the recording's own (calibration channel and ``camera_height_m`` /
        ``pitch_rad`` metadata), else those of the Tsai calibration an import kept in its metadata
        (:meth:`~detta_studio.recording.tsai.TsaiCamera.pinhole_ground`), else None."""
        from detta_studio.recording.importers import TSAI_CALIBRATION_KEY
        from detta_studio.recording.tsai import parse_tsai_calibration

        if self.intrinsics is not None and self.ground_plane is not None:
            return self.intrinsics, self.ground_plane
        meta = self.metadata.get("detta.recording", {})
        if TSAI_CALIBRATION_KEY not in meta:
            return None
        return parse_tsai_calibration(meta[TSAI_CALIBRATION_KEY], f"{self.path}: metadata {TSAI_CALIBRATION_KEY}").pinhole_ground()

    def ground_truth(self) -> dict[int, GroundTruth]:
        """Ground truth by frame index, from the ``/detta/gt/...`` channels (empty if the recording has none)."""
        if not self.has_topic(channels.GT_TRACKS):
            return {}
        tracks = self.by_frame(channels.GT_TRACKS, lambda m: m)
        heads = self.by_frame(channels.GT_HEAD, lambda m: m) if self.has_topic(channels.GT_HEAD) else {}
        skeletons = self.by_frame(channels.GT_SKELETON, lambda m: m) if self.has_topic(channels.GT_SKELETON) else {}
        try:
            return {i: channels.decode_ground_truth(m, heads.get(i), skeletons.get(i)) for i, m in tracks.items()}
        except (KeyError, ValueError, TypeError) as error:
            raise DettaError(f"{self.path}: ground truth channels: bad message ({error})") from None

    # -- life cycle ---------------------------------------------------------------------------------------------
    def close(self) -> None:
        self._stream.close()

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
