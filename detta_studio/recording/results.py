"""The results MCAP: a sink that writes the pipeline's :class:`FrameResult` s beside a copy of the input's frames.

The output holds the input's camera images, calibration and ground truth (copied byte for byte), the result
channels of :mod:`channels` (detections, tracks, raw and filtered head and skeleton), and
``foxglove.ImageAnnotations`` on ``/detta/annotations`` (results) and ``/detta/gt/annotations`` (ground truth) so
Foxglove and Rerun draw them over the image. Metadata ``detta.config`` holds the configuration used and
``detta.results`` names the source recording.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

from detta_studio.recording import channels
from detta_studio.recording.annotations import ground_truth_annotations, result_annotations
from detta_studio.recording.reader import Recording
from detta_studio.recording.writer import McapWriter
from detta_studio.types import FrameResult

METADATA_RESULTS = "detta.results"


class McapResultsSink:
    """Writes one results MCAP; use as a context manager, call :meth:`write` once per frame in order."""

    def __init__(self, path: str | os.PathLike, recording: Recording, config: dict, copy_depth: bool = False) -> None:
        self._writer = McapWriter(path)
        self._recording = recording
        for name, values in recording.metadata.items():
            if name not in (channels.METADATA_CONFIG, METADATA_RESULTS):
                self._writer.write_metadata(name, values)
        self._writer.write_config(config)
        self._writer.write_metadata(METADATA_RESULTS, {
            "source_recording": str(recording.path),
            "source_frames": str(len(recording)),
            "source_start_ns": str(recording.info.start_ns),
            "source_end_ns": str(recording.info.end_ns),
        })
        topics = [recording.image_topic]
        topics += [t for t in (recording.calibration_topic, recording.depth_topic if copy_depth else None) if t]
        topics += [t for t in (channels.GT_TRACKS, channels.GT_HEAD, channels.GT_SKELETON) if recording.has_topic(t)]
        self._copies: Iterator = recording.raw_messages(topics)
        self._pending = None

    def _copy_until(self, timestamp_ns: int) -> None:
        """Copies input messages logged at or before ``timestamp_ns``."""
        while True:
            if self._pending is None:
                self._pending = next(self._copies, None)
                if self._pending is None:
                    return
            if self._pending[2].log_time > timestamp_ns:
                return
            self._writer.copy_message(*self._pending)
            self._pending = None

    def write(self, result: FrameResult) -> None:
        """Writes one frame's results (and copies the input's messages up to this frame)."""
        frame, t = result.frame.index, result.frame.timestamp_ns
        self._copy_until(t)
        write = self._writer.write_json
        write(channels.DETECTIONS, t, channels.encode_detections(frame, t, result.detections))
        write(channels.TRACKS, t, channels.encode_tracks(frame, t, result.tracks))
        for topic, head in ((channels.HEAD_RAW, result.head_raw), (channels.HEAD_FILTERED, result.head)):
            if head is not None:
                write(topic, t, channels.encode_head(frame, t, head))
        for topic, skeleton in ((channels.SKELETON_RAW, result.skeleton_raw), (channels.SKELETON_FILTERED, result.skeleton)):
            if skeleton is not None:
                write(topic, t, channels.encode_skeleton(frame, t, skeleton))
        self._writer.write_annotations(channels.ANNOTATIONS, t, result_annotations(t, result.tracks, result.head, result.skeleton))
        if result.ground_truth is not None:
            self._writer.write_annotations(channels.GT_ANNOTATIONS, t, ground_truth_annotations(t, result.ground_truth))

    def close(self) -> None:
        self._writer.close()

    def abort(self) -> None:
        self._writer.abort()

    def __enter__(self) -> McapResultsSink:
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
