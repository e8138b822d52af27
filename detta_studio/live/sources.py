"""Frame sources for real-time runs: something that yields the project's :class:`~detta_studio.types.Frame` records
as they come, like :meth:`Recording.frames` does for a finished file.

* :class:`RecordingSource` — a finished MCAP recording, replayed at its recorded rate (``paced``);
* :class:`VideoSource` — OpenCV's ``VideoCapture``: a camera or video device (``0``, ``/dev/video0``), an RTSP or
  HTTP(S) stream (live), or a video file (``paced`` at its frame rate);
* :class:`McapFollowSource` — an MCAP file still being written, followed as ``tail -f`` does: the ``mcap``
  library's stream reader on a file that grows. A record not yet complete is waited for; the source ends when the
  writer finishes the file (its data-end record) or when the file has not grown for ``stall_timeout_s``.

Every source checks that its frames keep the first frame's size (:class:`DettaError` naming the frame otherwise)
and raises :class:`SourceEnded` with one line when a live source stalls or disconnects.
:func:`open_source` picks the source for a command-line ``SOURCE``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from detta_studio.errors import DettaError
from detta_studio.types import Frame, GroundPlane, Intrinsics

DEFAULT_STALL_TIMEOUT_S = 5.0
"""A live source that delivers nothing for this long has stalled."""

POLL_S = 0.005
"""How often a followed file is checked for growth, seconds."""

LIVE_URL_PREFIXES = ("rtsp://", "rtsps://", "http://", "https://", "udp://", "tcp://")


class SourceEnded(Exception):
    """A live source stopped delivering (stall, disconnect): the run ends cleanly; ``str()`` is the one line."""


class FrameSource(Protocol):
    """``name``: what to call the source in messages and outputs; ``paced``: its frames carry recorded timestamps
    and are to be replayed at them (files), else they come live at their own pace; ``fps``: the nominal frame rate
    (None = unknown). :meth:`frames` yields frames in order with ``index`` 0, 1, …"""

    name: str
    paced: bool
    fps: float | None

    def frames(self) -> Iterator[Frame]: ...

    def close(self) -> None: ...


class FrameSizeCheck:
    """Refuses frames whose size differs from the first one's (one line naming the source and frame)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.size: tuple[int, int] | None = None

    def __call__(self, frame: Frame) -> Frame:
        size = (frame.width, frame.height)
        if self.size is None:
            self.size = size
        elif size != self.size:
            raise DettaError(f"{self.name}: frame {frame.index} is {size[0]}x{size[1]}, the source started at "
                             f"{self.size[0]}x{self.size[1]}: refused")
        return frame


class RecordingSource:
    """A finished recording's frames ``start`` … ``stop`` (exclusive), replayed at the recorded rate. It opens the
    file on its own (its reader thread must not share a file position with the sinks' copies)."""

    paced = True

    def __init__(self, path: str | os.PathLike, start: int = 0, stop: int | None = None, depth: bool = True) -> None:
        from detta_studio.recording.reader import Recording

        self.recording = Recording(path)
        self.name = str(self.recording.path)
        self.fps = self.recording.info.fps or None
        self.start, self.stop, self.depth = start, stop, depth

    def frames(self) -> Iterator[Frame]:
        check = FrameSizeCheck(self.name)
        for frame in self.recording.frames(self.start, self.stop, depth=self.depth):
            yield check(frame)

    def close(self) -> None:
        self.recording.close()


class VideoSource:
    """OpenCV ``VideoCapture`` on ``spec``: a device index or ``/dev/videoN`` (live), an RTSP/HTTP URL (live) or a
    video file (paced by its frames' presentation times). Live frames are stamped with the wall
    clock (ns) at arrival. ``stall_timeout_s`` bounds how long OpenCV may wait to open or read a live stream."""

    def __init__(self, spec: str, stall_timeout_s: float = DEFAULT_STALL_TIMEOUT_S) -> None:
        import cv2

        self.name = spec
        device = spec.isdigit() or spec.startswith("/dev/video")
        self.paced = not device and not spec.lower().startswith(LIVE_URL_PREFIXES)
        if self.paced and not Path(spec).is_file():
            raise DettaError(f"{spec}: no such file")
        timeout_ms = int(1000 * stall_timeout_s)
        parameters = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, timeout_ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, timeout_ms]
        target: Any = int(spec) if spec.isdigit() else spec
        self._capture = cv2.VideoCapture(target, cv2.CAP_ANY, parameters)
        if not self._capture.isOpened():
            raise DettaError(f"{spec}: cannot open as a video source (camera, stream or video file)")
        fps = float(self._capture.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = fps if 0 < fps < 1000 else None
        if self.paced and self.fps is None:
            raise DettaError(f"{spec}: the video has no frame rate")

    def frames(self) -> Iterator[Frame]:
        import cv2

        from detta_studio.recording.importers import video_frame_time_ns

        check = FrameSizeCheck(self.name)
        index, timestamp_ns = 0, None
        while True:
            ok, bgr = self._capture.read()
            if not ok or bgr is None:
                if self.paced:
                    return  # end of the file
                raise SourceEnded(f"{self.name}: the stream stopped delivering frames (disconnected or stalled)")
            if self.paced:
                timestamp_ns = video_frame_time_ns(self._capture, index, self.fps, timestamp_ns)
            else:
                timestamp_ns = time.time_ns()
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB) if bgr.ndim == 3 else np.repeat(bgr[:, :, None], 3, axis=2)
            yield check(Frame(timestamp_ns, index, rgb))
            index += 1

    def close(self) -> None:
        self._capture.release()


class _GrowingFile:
    """A read-only file object over a file that is still being written: :meth:`read` returns exactly the bytes asked
    for, waiting (``poll_s``) while the file has not grown that far; after ``stall_timeout_s`` without growth it
    raises :class:`SourceEnded`. ``stopped()`` ends the wait early (the caller is closing)."""

    def __init__(self, path: Path, stall_timeout_s: float, poll_s: float = POLL_S,
                 stopped: Callable[[], bool] = lambda: False) -> None:
        self.path = path
        self._file = open(path, "rb")
        self.stall_timeout_s, self.poll_s, self.stopped = stall_timeout_s, poll_s, stopped

    def read(self, size: int) -> bytes:
        parts, missing = [], size
        last_growth = time.monotonic()
        while missing > 0:
            data = self._file.read(missing)
            if data:
                parts.append(data)
                missing -= len(data)
                last_growth = time.monotonic()
                continue
            if self.stopped():
                raise SourceEnded(f"{self.path}: stopped while waiting for data")
            if time.monotonic() - last_growth > self.stall_timeout_s:
                raise SourceEnded(f"{self.path}: the file has not grown for {self.stall_timeout_s:g} s "
                                  "(the writer stalled or died without finishing it)")
            time.sleep(self.poll_s)
        return b"".join(parts)

    def close(self) -> None:
        self._file.close()


class McapFollowSource:
    """An MCAP file being written, followed record by record. ``image_topic`` / ``depth_topic``: override discovery
    (the first colour image channel; the first depth image channel; ``depth=False`` ignores depth). Depth is paired
    with the colour frame nearest in time within ``depth_tolerance_ns``; the calibration and the ground plane
    (metadata ``detta.recording``) are taken from the file when they appear in it. Frames are stamped with their log
    time and come as the writer writes them (not paced)."""

    paced = False

    def __init__(self, path: str | os.PathLike, stall_timeout_s: float = DEFAULT_STALL_TIMEOUT_S, image_topic: str | None = None,
                 depth_topic: str | None = None, depth: bool = True, depth_tolerance_ns: int = 20_000_000) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise DettaError(f"{self.path}: no such file")
        self.name = str(self.path)
        self.fps = None
        self.stall_timeout_s = stall_timeout_s
        self.image_topic, self.depth_topic, self.depth = image_topic, depth_topic, depth
        self.depth_tolerance_ns = depth_tolerance_ns
        self.intrinsics: Intrinsics | None = None
        self.ground_plane: GroundPlane | None = None
        self.finished = False  # the writer finished the file
        self._closed = False
        self._stream: _GrowingFile | None = None

    def frames(self) -> Iterator[Frame]:
        from mcap.exceptions import McapError
        from mcap.records import Channel, DataEnd, Footer, Message, Metadata, Schema
        from mcap.stream_reader import StreamReader

        from detta_studio.recording import channels
        from detta_studio.recording.reader import (CALIBRATION_SCHEMAS, IMAGE_SCHEMAS, decode_calibration, decode_image,
                                                   decoder_factories, encoding_kind, image_kind)

        factories = decoder_factories()
        schemas: dict[int, Schema] = {}
        channels_by_id: dict[int, Channel] = {}
        decoders: dict[int, Callable[[bytes], Any]] = {}
        kinds: dict[int, str | None] = {}  # channel id → "color", "depth", "calibration" or None
        check = FrameSizeCheck(self.name)
        self._stream = _GrowingFile(self.path, self.stall_timeout_s, stopped=lambda: self._closed)
        reader = StreamReader(self._stream, validate_crcs=False)
        pending: list = []  # [colour message, decoded colour message, best depth (message, decoded) or None]
        last_depth = None  # the latest depth message, for a colour image logged right after it
        index = 0

        def decode(message: Message) -> Any:
            channel = channels_by_id[message.channel_id]
            decoder = decoders.get(channel.id)
            if decoder is None:
                schema = schemas.get(channel.schema_id)
                for factory in factories:
                    decoder = factory.decoder_for(channel.message_encoding, schema)
                    if decoder is not None:
                        break
                else:
                    raise DettaError(f"{self.path}: topic {channel.topic}: no decoder for encoding {channel.message_encoding!r}")
                decoders[channel.id] = decoder
            try:
                return decoder(message.data)
            except Exception as error:  # decoders raise many types on bad bytes
                raise DettaError(f"{self.path}: topic {channel.topic}: message at {message.log_time} ns does not decode ({error})") from None

        def kind_of(message: Message) -> str | None:
            """'color', 'depth', 'calibration' or None (a channel this source does not use), once per channel."""
            if message.channel_id not in kinds:
                channel = channels_by_id[message.channel_id]
                schema = schemas.get(channel.schema_id)
                name = schema.name if schema else ""
                kind = None
                if name in CALIBRATION_SCHEMAS:
                    kind = "calibration"
                elif name in IMAGE_SCHEMAS:
                    encoding = channel.metadata.get("encoding")
                    candidate = encoding_kind(encoding) if encoding and "Compressed" not in name else image_kind(name, decode(message))
                    wanted = {"depth": self.depth_topic, "color": self.image_topic}.get(candidate)
                    taken = candidate in kinds.values()
                    if candidate and (channel.topic == wanted if wanted else not taken) and (candidate == "color" or self.depth):
                        kind = candidate
                kinds[message.channel_id] = kind
            return kinds[message.channel_id]

        def frame_of(entry: list) -> Frame:
            nonlocal index
            colour, colour_schema = entry[0], schemas[channels_by_id[entry[0].channel_id].schema_id].name
            try:
                rgb = decode_image(colour_schema, entry[1])
                depth = None
                if entry[2] is not None:
                    depth_message, depth_decoded = entry[2]
                    depth = decode_image(schemas[channels_by_id[depth_message.channel_id].schema_id].name, depth_decoded)
            except ValueError as error:
                raise DettaError(f"{self.path}: image at {colour.log_time} ns: {error}") from None
            if depth is not None and depth.shape != rgb.shape[:2]:
                depth = None
            frame = Frame(int(colour.log_time), index, rgb, depth, self.intrinsics, self.ground_plane)
            index += 1
            return check(frame)

        def depth_expected() -> bool:
            return self.depth and any(k == "depth" for k in kinds.values())

        try:
            for record in reader.records:
                if isinstance(record, (DataEnd, Footer)):
                    self.finished = True
                    break
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels_by_id[record.id] = record
                elif isinstance(record, Metadata) and record.name == channels.METADATA_RECORDING:
                    meta = record.metadata
                    if "camera_height_m" in meta and "pitch_rad" in meta:
                        self.ground_plane = GroundPlane(float(meta["camera_height_m"]), float(meta["pitch_rad"]))
                    if "fps" in meta:
                        self.fps = float(meta["fps"])
                elif isinstance(record, Message) and record.channel_id in channels_by_id:
                    kind = kind_of(record)
                    if pending and record.log_time > pending[0].log_time + self.depth_tolerance_ns:
                        yield frame_of(pending)  # no depth will come nearer than the tolerance
                        pending = []
                    if kind == "calibration" and self.intrinsics is None:
                        channel = channels_by_id[record.channel_id]
                        try:
                            self.intrinsics = decode_calibration(schemas[channel.schema_id].name, decode(record))
                        except ValueError as error:
                            raise DettaError(f"{self.path}: topic {channel.topic}: {error}") from None
                    elif kind == "color":
                        if pending:
                            yield frame_of(pending)
                        near = last_depth is not None and abs(record.log_time - last_depth.log_time) <= self.depth_tolerance_ns
                        pending = [record, decode(record), (last_depth, decode(last_depth)) if near else None]
                        if not depth_expected():
                            yield frame_of(pending)
                            pending = []
                    elif kind == "depth":
                        last_depth = record
                    if kind == "depth" and pending:
                        gap = abs(record.log_time - pending[0].log_time)
                        best = pending[2]
                        if gap <= self.depth_tolerance_ns and (best is None or gap < abs(best[0].log_time - pending[0].log_time)):
                            pending[2] = (record, decode(record))
                        if record.log_time >= pending[0].log_time:
                            yield frame_of(pending)  # later depth images are further away
                            pending = []
        except (McapError, ValueError) as error:
            raise DettaError(f"{self.path}: not a readable MCAP stream ({type(error).__name__}: {error})") from None
        finally:
            self._stream.close()
        if pending:
            yield frame_of(pending)  # the writer finished: the last frame is complete

    def close(self) -> None:
        self._closed = True


def open_source(spec: str, stall_timeout_s: float = DEFAULT_STALL_TIMEOUT_S, depth: bool = True,
                start: int = 0, stop: int | None = None):
    """The source a command-line ``SOURCE`` names, and the finished :class:`Recording` behind it (or None; opened
    apart from the source's own, for ground truth and the sinks):
    ``*.mcap`` — a finished recording (replayed at its rate) or, while it is being written (no summary yet),
    followed (an unfinished file unchanged for longer than ``stall_timeout_s`` is refused: truncated); a digit or
    ``/dev/video*`` — a camera; ``rtsp://``, ``http(s)://`` … — a stream; any other file — a video file (played at
    its rate)."""
    from detta_studio.recording.reader import Recording, mcap_is_finished

    path = Path(spec)
    if path.suffix == ".mcap":
        if not path.is_file():
            raise DettaError(f"{spec}: no such file")
        if mcap_is_finished(path):
            return RecordingSource(path, start, stop, depth), Recording(path)
        unchanged_s = time.time() - path.stat().st_mtime
        if unchanged_s > stall_timeout_s:  # no writer is at it: following would wait out the stall timeout for nothing
            raise DettaError(f"{spec}: not a finished MCAP file and unchanged for {unchanged_s:.0f} s (truncated, or its "
                             "writer died; a file still being written is followed)")
        return McapFollowSource(path, stall_timeout_s, depth=depth), None
    return VideoSource(spec, stall_timeout_s), None


def describe(source) -> dict:
    """A JSON description of a source (for outputs)."""
    return {"name": source.name, "kind": type(source).__name__, "paced": source.paced, "fps": source.fps}
