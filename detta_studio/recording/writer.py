"""Writing MCAP recordings and results: foxglove protobuf sensor messages, the project's JSON channels, metadata.

The file appears at its final path only when :meth:`McapWriter.close` completes; an exception inside the
``with`` block leaves nothing behind.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.descriptor import FileDescriptor
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from google.protobuf.message import Message as ProtobufMessage
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from detta_studio.files import CompleteOrDiscard, replace_atomically, temporary_beside
from detta_studio.recording import channels
from detta_studio.types import Intrinsics


def file_descriptor_set(message_class: type[ProtobufMessage]) -> bytes:
    """The serialised FileDescriptorSet of a protobuf message type and all the files it imports."""
    files = FileDescriptorSet()
    seen: set[str] = set()

    def add(descriptor: FileDescriptor) -> None:
        if descriptor.name in seen:
            return
        seen.add(descriptor.name)
        for dependency in descriptor.dependencies:
            add(dependency)
        descriptor.CopyToProto(files.file.add())

    add(message_class.DESCRIPTOR.file)
    return files.SerializeToString()


def set_timestamp(message: ProtobufMessage, timestamp_ns: int) -> None:
    """Sets a foxglove message's ``timestamp`` field (seconds + nanoseconds) from ``timestamp_ns``."""
    message.timestamp.seconds, message.timestamp.nanos = divmod(int(timestamp_ns), 1_000_000_000)


class McapWriter(CompleteOrDiscard):
    """Writes one MCAP file atomically (to ``<name>.tmp-<pid>``, renamed on :meth:`close`), each chunk holding
    messages of one channel.

    Use as a context manager. Channels are registered on first use; JSON channels of the project get the schema of
    :data:`channels.TOPIC_SCHEMAS`.
    """

    def __init__(self, path: str | os.PathLike, compression: str = "zstd", profile: str = "") -> None:
        self.path = Path(path)
        self._temporary = temporary_beside(self.path)
        self._stream = open(self._temporary, "wb")
        kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        self._chunk_size = 1 << 20
        self._writer = Writer(self._stream, chunk_size=self._chunk_size, compression=kind)
        # Messages are written per channel in blocks of about one chunk, so every chunk holds one channel: a reader
        # of the colour frames then never decompresses depth, and the reverse.
        self._blocks: dict[int, list[tuple[int, bytes, int, int]]] = {}
        self._block_bytes: dict[int, int] = {}
        self._writer.start(profile=profile, library="detta-studio")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence = 0
        self._closed = False

    # -- registration -------------------------------------------------------------------------------------------
    def _protobuf_channel(self, topic: str, message_class: type[ProtobufMessage], metadata: dict[str, str] | None = None) -> int:
        if topic not in self._channels:
            name = message_class.DESCRIPTOR.full_name
            if name not in self._schemas:
                self._schemas[name] = self._writer.register_schema(
                    name=name, encoding=SchemaEncoding.Protobuf, data=file_descriptor_set(message_class)
                )
            self._channels[topic] = self._writer.register_channel(topic, MessageEncoding.Protobuf, self._schemas[name], metadata or {})
        return self._channels[topic]

    def _json_channel(self, topic: str, schema_name: str) -> int:
        if topic not in self._channels:
            if schema_name not in self._schemas:
                schema = json.dumps(channels.SCHEMAS[schema_name]).encode()
                self._schemas[schema_name] = self._writer.register_schema(schema_name, SchemaEncoding.JSONSchema, schema)
            self._channels[topic] = self._writer.register_channel(topic, MessageEncoding.JSON, self._schemas[schema_name])
        return self._channels[topic]

    def _add(self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None) -> None:
        """Queues a message in its channel's block; a full block is written as chunks of its own."""
        self._sequence += 1
        block = self._blocks.setdefault(channel_id, [])
        block.append((int(log_time), data, int(log_time if publish_time is None else publish_time), self._sequence))
        self._block_bytes[channel_id] = self._block_bytes.get(channel_id, 0) + len(data)
        if self._block_bytes[channel_id] >= self._chunk_size:
            self._write_block(channel_id)

    def _write_block(self, channel_id: int) -> None:
        self._writer.flush()  # end the chunk in progress, which holds another channel's block
        for log_time, data, publish_time, sequence in self._blocks.pop(channel_id, []):
            self._writer.add_message(channel_id, log_time, data, publish_time, sequence)
        self._writer.flush()
        self._block_bytes[channel_id] = 0

    def copy_message(self, schema, channel, message) -> None:
        """Copies a message read from another MCAP (mcap ``Schema``, ``Channel``, ``Message`` records) unchanged."""
        if channel.topic not in self._channels:
            key = f"copied:{schema.name}:{schema.encoding}" if schema else "copied:"
            if key not in self._schemas:
                self._schemas[key] = self._writer.register_schema(schema.name, schema.encoding, schema.data) if schema else 0
            self._channels[channel.topic] = self._writer.register_channel(
                channel.topic, channel.message_encoding, self._schemas[key], dict(channel.metadata)
            )
        self._add(self._channels[channel.topic], message.log_time, message.data, message.publish_time)

    # -- messages -----------------------------------------------------------------------------------------------
    def write_protobuf(self, topic: str, timestamp_ns: int, message: ProtobufMessage) -> None:
        """Writes any protobuf message (e.g. a foxglove schema) on ``topic``."""
        self._add(self._protobuf_channel(topic, type(message)), timestamp_ns, message.SerializeToString())

    def write_compressed_image(self, topic: str, timestamp_ns: int, data: bytes, fmt: str = "jpeg", frame_id: str = "camera") -> None:
        """Writes already-encoded image bytes as ``foxglove.CompressedImage``."""
        message = CompressedImage(frame_id=frame_id, data=data, format=fmt)
        set_timestamp(message, timestamp_ns)
        self.write_protobuf(topic, timestamp_ns, message)

    def write_rgb(self, topic: str, timestamp_ns: int, rgb: np.ndarray, quality: int = 90, frame_id: str = "camera") -> None:
        """JPEG-encodes an (H, W, 3) uint8 RGB image and writes it as ``foxglove.CompressedImage``."""
        ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
        if not ok:
            raise ValueError("JPEG encoding failed")
        self.write_compressed_image(topic, timestamp_ns, jpeg.tobytes(), "jpeg", frame_id)

    def write_depth(self, topic: str, timestamp_ns: int, depth_m: np.ndarray, encoding: str = "16UC1", frame_id: str = "camera") -> None:
        """Writes an (H, W) float depth map in metres as ``foxglove.RawImage``: ``16UC1`` millimetres (0 = unknown,
        as RGB-D sensors publish it) or ``32FC1`` metres."""
        depth = np.nan_to_num(np.asarray(depth_m, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
        if encoding == "16UC1":
            pixels = np.clip(np.round(depth * 1000.0), 0, 65535).astype("<u2")
        elif encoding == "32FC1":
            pixels = depth.astype("<f4")
        else:
            raise ValueError(f"depth encoding {encoding!r}: expected 16UC1 or 32FC1")
        height, width = pixels.shape
        message = RawImage(
            frame_id=frame_id, width=width, height=height, encoding=encoding, step=width * pixels.itemsize, data=pixels.tobytes()
        )
        set_timestamp(message, timestamp_ns)
        # The encoding in the channel's metadata lets readers classify the topic from the summary alone.
        channel = self._protobuf_channel(topic, RawImage, {"encoding": encoding})
        self._add(channel, timestamp_ns, message.SerializeToString())

    def write_calibration(self, topic: str, timestamp_ns: int, intrinsics: Intrinsics, frame_id: str = "camera") -> None:
        """Writes ``foxglove.CameraCalibration`` (plumb-bob distortion, identity rectification)."""
        k = intrinsics.matrix
        projection = np.hstack([k, np.zeros((3, 1))])
        message = CameraCalibration(
            frame_id=frame_id,
            width=intrinsics.width,
            height=intrinsics.height,
            distortion_model="plumb_bob",
            D=list(intrinsics.distortion or (0.0, 0.0, 0.0, 0.0, 0.0)),
            K=k.ravel().tolist(),
            R=np.eye(3).ravel().tolist(),
            P=projection.ravel().tolist(),
        )
        set_timestamp(message, timestamp_ns)
        self.write_protobuf(topic, timestamp_ns, message)

    def write_annotations(self, topic: str, timestamp_ns: int, annotations: ImageAnnotations) -> None:
        """Writes ``foxglove.ImageAnnotations`` (drawn over the image by Foxglove and Rerun)."""
        self.write_protobuf(topic, timestamp_ns, annotations)

    def write_json(self, topic: str, timestamp_ns: int, message: dict[str, Any], schema_name: str | None = None) -> None:
        """Writes one JSON message; the schema defaults to the one :data:`channels.TOPIC_SCHEMAS` gives the topic."""
        schema_name = schema_name or channels.TOPIC_SCHEMAS[topic]
        self._add(self._json_channel(topic, schema_name), timestamp_ns, channels.dumps(message))

    def write_metadata(self, name: str, values: dict[str, str]) -> None:
        """Writes an MCAP metadata record (string keys and values)."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in values.items()})

    def write_config(self, config: dict[str, Any]) -> None:
        """Records the configuration that produced this file, as JSON, in metadata ``detta.config``."""
        self.write_metadata(channels.METADATA_CONFIG, {"json": json.dumps(config, sort_keys=True, default=str)})

    # -- life cycle ---------------------------------------------------------------------------------------------
    def close(self) -> None:
        """Finishes the file (summary, index) and moves it to its final path."""
        if self._closed:
            return
        self._closed = True
        try:
            for channel_id in list(self._blocks):
                self._write_block(channel_id)
            self._writer.finish()
            self._stream.close()
            replace_atomically(self._temporary, self.path)
        except BaseException:
            self._stream.close()
            self._temporary.unlink(missing_ok=True)
            raise

    def abort(self) -> None:
        """Discards the partial file."""
        if self._closed:
            return
        self._closed = True
        self._stream.close()
        self._temporary.unlink(missing_ok=True)
