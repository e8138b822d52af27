"""A sink that serves the run live to the Foxglove app over the Foxglove WebSocket protocol (``foxglove-sdk``).

:class:`FoxgloveServerSink` starts a WebSocket server (127.0.0.1 by default) and publishes, per frame, the same
channels the results MCAP holds: the camera image (``/camera/color``, ``foxglove.CompressedImage`` JPEG),
``foxglove.ImageAnnotations`` of the results and of the ground truth (``/detta/annotations``,
``/detta/gt/annotations``) and the JSON channels (detections, tracks, raw and filtered head and skeleton, with their
JSON Schemas). The protobuf messages are the project's own (``foxglove-schemas-protobuf``, the same bytes the MCAP
holds), sent with their FileDescriptorSet as schema. A frame's messages are encoded only for the channels some
client has subscribed to, so with nobody watching the sink costs next to nothing. In the Foxglove app: *Open
connection* → ``ws://127.0.0.1:PORT``.
"""

from __future__ import annotations

import json
import threading

import cv2
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations

from detta_studio.errors import DettaError
from detta_studio.recording import channels
from detta_studio.recording.annotations import ground_truth_annotations, result_annotations
from detta_studio.recording.writer import file_descriptor_set, set_timestamp
from detta_studio.types import FrameResult

JPEG_QUALITY = 85

JSON_TOPICS = (channels.DETECTIONS, channels.TRACKS, channels.HEAD_RAW, channels.HEAD_FILTERED,
               channels.SKELETON_RAW, channels.SKELETON_FILTERED)


class _Subscriptions:
    """The foxglove ServerListener: how many clients are subscribed to each topic."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {}

    def on_subscribe(self, client, channel) -> None:
        with self._lock:
            self.counts[channel.topic] = self.counts.get(channel.topic, 0) + 1

    def on_unsubscribe(self, client, channel) -> None:
        with self._lock:
            self.counts[channel.topic] = max(self.counts.get(channel.topic, 0) - 1, 0)

    def watched(self, topic: str) -> bool:
        return self.counts.get(topic, 0) > 0


class FoxgloveServerSink:
    """Use as a context manager (starts and stops the server); :meth:`write` publishes one frame. ``port`` 0 picks a
    free port (read :attr:`port` inside the ``with`` block)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, name: str = "detta-studio") -> None:
        self.host, self.requested_port, self.name = host, port, name
        self.port: int | None = None
        self.subscriptions = _Subscriptions()
        self._server = None

    def __enter__(self) -> FoxgloveServerSink:
        import foxglove

        if self.host not in ("127.0.0.1", "localhost", "::1"):
            print(f"warning: the Foxglove server binds {self.host}: anyone who can reach it sees the run", flush=True)
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(name=self.name, host=self.host, port=self.requested_port,
                                                 context=self._context, server_listener=self.subscriptions)
        except Exception as error:  # the SDK raises its own types for a port in use or a bad address
            raise DettaError(f"Foxglove server on {self.host}:{self.requested_port}: {error}") from None
        self.port = self._server.port

        def protobuf(topic: str, message_class) -> foxglove.Channel:
            schema = foxglove.Schema(name=message_class.DESCRIPTOR.full_name, encoding="protobuf",
                                     data=file_descriptor_set(message_class))
            return foxglove.Channel(topic, schema=schema, message_encoding="protobuf", context=self._context)

        self._image = protobuf(channels.COLOR, CompressedImage)
        self._annotations = protobuf(channels.ANNOTATIONS, ImageAnnotations)
        self._gt_annotations = protobuf(channels.GT_ANNOTATIONS, ImageAnnotations)
        self._json = {}
        for topic in JSON_TOPICS:
            schema_name = channels.TOPIC_SCHEMAS[topic]
            schema = foxglove.Schema(name=schema_name, encoding="jsonschema", data=json.dumps(channels.SCHEMAS[schema_name]).encode())
            self._json[topic] = foxglove.Channel(topic, schema=schema, message_encoding="json", context=self._context)
        return self

    def write(self, result: FrameResult) -> None:
        """Publishes one frame's image, annotations and JSON messages on the channels someone watches."""
        watched = self.subscriptions.watched
        frame, t = result.frame.index, result.frame.timestamp_ns
        if watched(channels.COLOR):
            ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(result.frame.rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
            if ok:
                message = CompressedImage(frame_id="camera", data=jpeg.tobytes(), format="jpeg")
                set_timestamp(message, t)
                self._image.log(message.SerializeToString(), log_time=t)
        if watched(channels.ANNOTATIONS):
            drawn = result_annotations(t, result.tracks, result.head, result.skeleton, result.head_raw, result.skeleton_raw)
            self._annotations.log(drawn.SerializeToString(), log_time=t)
        if watched(channels.GT_ANNOTATIONS) and result.ground_truth is not None:
            self._gt_annotations.log(ground_truth_annotations(t, result.ground_truth).SerializeToString(), log_time=t)
        encoders = {channels.DETECTIONS: (channels.encode_detections, result.detections), channels.TRACKS: (channels.encode_tracks, result.tracks),
                    channels.HEAD_RAW: (channels.encode_head, result.head_raw), channels.HEAD_FILTERED: (channels.encode_head, result.head),
                    channels.SKELETON_RAW: (channels.encode_skeleton, result.skeleton_raw),
                    channels.SKELETON_FILTERED: (channels.encode_skeleton, result.skeleton)}
        for topic, (encode, record) in encoders.items():
            if record is not None and watched(topic):
                self._json[topic].log(channels.dumps(encode(frame, t, record)), log_time=t)

    def __exit__(self, *exc: object) -> None:
        if self._server is not None:
            self._server.stop()
            self._server = None
