"""The results MCAP: a sink that writes the pipeline's :class:`FrameResult` s beside a copy of the input's frames.

The output holds the input's camera images, calibration and ground truth (copied byte for byte), the result
channels of :mod:`channels` (detections, tracks, raw and filtered head and skeleton),
``foxglove.ImageAnnotations`` on ``/detta/annotations`` (results) and ``/detta/gt/annotations`` (ground truth) so
Foxglove draws them over the image, and ``/detta/annotated_image``: the frame with both drawn in
(:func:`annotations.draw_annotations`), which Rerun's own MCAP loader shows, since it does not draw
``ImageAnnotations``. Metadata ``detta.config`` holds the configuration used and
``detta.results`` names the source recording.

:func:`read_results` reads such a file back into :class:`FrameResult` s (for the viewers), and
:func:`check_results_source` tells whether a results file belongs to a given recording.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations

from detta_studio.errors import DettaError
from detta_studio.files import CompleteOrDiscard
from detta_studio.recording import channels
from detta_studio.recording.annotations import draw_annotations, ground_truth_annotations, result_annotations
from detta_studio.recording.reader import Recording
from detta_studio.recording.writer import McapWriter
from detta_studio.types import Detections, Frame, FrameResult, GroundTruth, HeadOrientation, Skeleton, Tracks

METADATA_RESULTS = "detta.results"
METADATA_STATS = "detta.stats"
"""Metadata holding the run's stats (:meth:`PipelineStats.to_json`) as ``{"json": ...}``, written at the end."""


class McapResultsSink(CompleteOrDiscard):
    """Writes one results MCAP; use as a context manager, call :meth:`write` once per frame in order.
    ``annotated_images``: also write ``/detta/annotated_image`` (one JPEG per frame, about a copied frame's size);
    ``ground_truth_annotations``: also write ``/detta/gt/annotations`` (where the input has ground truth).
    ``recording`` None (a live source, named ``source_name``): each frame's image is written (JPEG, on
    ``/camera/color``), and the calibration once, instead of copying them; ``detta.results`` then names the source
    and the frames written (no content id), recorded when the file is closed."""

    def __init__(self, path: str | os.PathLike, recording: Recording | None, config: dict, copy_depth: bool = False,
                 annotated_images: bool = True, ground_truth_annotations: bool = True, source_name: str = "") -> None:
        self._annotated_images = annotated_images
        self._ground_truth_annotations = ground_truth_annotations
        self._writer = McapWriter(path)
        self._recording = recording
        self._pending = None
        if recording is None:
            self._writer.write_config(config)
            self._copies: Iterator | None = None
            self._calibrated = False
            self._source_name = source_name
            self._live_frames, self._live_first_ns, self._live_last_ns = 0, 0, 0  # frames written, their time span
            return
        for name, values in recording.metadata.items():
            if name not in (channels.METADATA_CONFIG, METADATA_RESULTS):
                self._writer.write_metadata(name, values)
        self._writer.write_config(config)
        self._writer.write_metadata(METADATA_RESULTS, {
            "source_recording": str(recording.path),
            "source_frames": str(len(recording)),
            "source_start_ns": str(recording.info.start_ns),
            "source_end_ns": str(recording.info.end_ns),
            "source_content_id": recording.content_id,
        })
        topics = [t for t in (recording.calibration_topic, recording.depth_topic if copy_depth else None) if t]
        topics += [t for t in (channels.GT_TRACKS, channels.GT_HEAD, channels.GT_SKELETON) if recording.has_topic(t)]
        self._copies = recording.raw_messages(topics)
        self._next_image = 0  # the camera frames are copied in frame order, up to the latest frame written

    def _copy_images_through(self, frame: int) -> None:
        """Copies the input's camera frames ``_next_image`` .. ``frame`` (in the input's frame order, so frame i of
        the results file is frame i of the input whatever the timestamps)."""
        for _, schema, channel, message in self._recording.image_records(self._next_image, frame + 1):
            self._writer.copy_message(schema, channel, message)
        self._next_image = max(self._next_image, frame + 1)

    def _copy_until(self, timestamp_ns: int) -> None:
        """Copies the other input messages (calibration, depth, ground truth) logged at or before ``timestamp_ns``."""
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
        if self._copies is not None:
            self._copy_images_through(frame)
            self._copy_until(t)
        else:
            if result.frame.intrinsics is not None and not self._calibrated:
                self._writer.write_calibration(channels.CALIBRATION, t, result.frame.intrinsics)
                self._calibrated = True
            self._writer.write_rgb(channels.COLOR, t, result.frame.rgb)
            if self._live_frames == 0:
                self._live_first_ns = t
            self._live_last_ns = t
            self._live_frames += 1
        write = self._writer.write_json
        write(channels.DETECTIONS, t, channels.encode_detections(frame, t, result.detections))
        write(channels.TRACKS, t, channels.encode_tracks(frame, t, result.tracks))
        for topic, head in ((channels.HEAD_RAW, result.head_raw), (channels.HEAD_FILTERED, result.head)):
            if head is not None:
                write(topic, t, channels.encode_head(frame, t, head))
        for topic, skeleton in ((channels.SKELETON_RAW, result.skeleton_raw), (channels.SKELETON_FILTERED, result.skeleton)):
            if skeleton is not None:
                write(topic, t, channels.encode_skeleton(frame, t, skeleton))
        truth, drawn = frame_annotations(result, with_truth=self._ground_truth_annotations or self._annotated_images)
        self._writer.write_annotations(channels.ANNOTATIONS, t, drawn)
        if truth is not None and self._ground_truth_annotations:
            self._writer.write_annotations(channels.GT_ANNOTATIONS, t, truth)
        if self._annotated_images:
            self._writer.write_rgb(channels.ANNOTATED_IMAGE, t, annotated_rgb(result.frame.rgb, truth, drawn), quality=85)

    def write_stats(self, stats: dict) -> None:
        """Records the run's stats JSON (timing per stage, analyses, config) in metadata ``detta.stats``; call it
        once, after the last frame and before the file is closed."""
        self._writer.write_metadata(METADATA_STATS, {"json": json.dumps(stats, default=str)})  # stage order kept

    def close(self) -> None:
        if self._recording is None:
            self._writer.write_metadata(METADATA_RESULTS, {"source_recording": self._source_name,
                                                           "source_frames": str(self._live_frames),
                                                           "source_start_ns": str(self._live_first_ns),
                                                           "source_end_ns": str(self._live_last_ns)})
        self._writer.close()

    def abort(self) -> None:
        self._writer.abort()


def frame_annotations(result: FrameResult, with_truth: bool = True) -> tuple[ImageAnnotations | None, ImageAnnotations]:
    """(the ground truth drawn, or None without it or ``with_truth`` False; the results drawn) of one frame: what
    ``/detta/gt/annotations`` and ``/detta/annotations`` hold."""
    t = result.frame.timestamp_ns
    truth = ground_truth_annotations(t, result.ground_truth) if with_truth and result.ground_truth is not None else None
    return truth, result_annotations(t, result.tracks, result.head, result.skeleton, result.head_raw, result.skeleton_raw)


def annotated_rgb(rgb: np.ndarray, truth: ImageAnnotations | None, drawn: ImageAnnotations) -> np.ndarray:
    """``rgb`` (H, W, 3) with the ground truth (if any) and then the results drawn in: ``/detta/annotated_image``."""
    return draw_annotations(rgb, *([truth] if truth is not None else []), drawn)


def stored_stats(results: Recording) -> dict | None:
    """The stats JSON a results file recorded (``detta.stats``), or None (files written before it existed)."""
    text = results.metadata.get(METADATA_STATS, {}).get("json")
    return None if text is None else json.loads(text)


@dataclass(frozen=True)
class StoredResults:
    """The pipeline output held by a results MCAP, by 0-based frame index of the source recording.

    ``source``: the ``detta.results`` metadata (source path, frame count, first and last frame time in ns).
    ``config``: the configuration that produced the file. A dict of head / skeleton records is empty when the
    module was off; ``ground_truth`` is empty when the source had none.
    """

    path: str
    source: dict[str, str]
    config: dict[str, Any]
    detections: dict[int, Detections]
    tracks: dict[int, Tracks]
    head_raw: dict[int, HeadOrientation] = field(default_factory=dict)
    head: dict[int, HeadOrientation] = field(default_factory=dict)
    skeleton_raw: dict[int, Skeleton] = field(default_factory=dict)
    skeleton: dict[int, Skeleton] = field(default_factory=dict)
    ground_truth: dict[int, GroundTruth] = field(default_factory=dict)

    def result(self, frame: Frame) -> FrameResult:
        """The :class:`FrameResult` of ``frame`` (matched by its index)."""
        i = frame.index
        return FrameResult(
            frame=frame,
            detections=self.detections.get(i, Detections.empty()),
            tracks=self.tracks.get(i, Tracks.empty()),
            head_raw=self.head_raw.get(i),
            head=self.head.get(i),
            skeleton_raw=self.skeleton_raw.get(i),
            skeleton=self.skeleton.get(i),
            ground_truth=self.ground_truth.get(i),
        )


def is_results_file(recording: Recording) -> bool:
    """True when ``recording`` was written by :class:`McapResultsSink`."""
    return METADATA_RESULTS in recording.metadata


def read_results(results: Recording) -> StoredResults:
    """Reads every result channel of a results MCAP. Raises DettaError naming the file when it is not a results
    file or lacks the tracks channel."""
    if not is_results_file(results):
        raise DettaError(f"{results.path}: not a results file (no {METADATA_RESULTS} metadata; write one with detta run)")
    if not results.has_topic(channels.TRACKS):
        raise DettaError(f"{results.path}: no channel {channels.TRACKS}: the results file is incomplete")

    def by_frame(topic: str, decode: Callable[[dict], Any]) -> dict[int, Any]:
        return results.by_frame(topic, decode) if results.has_topic(topic) else {}

    config_json = results.metadata.get(channels.METADATA_CONFIG, {}).get("json", "{}")
    return StoredResults(
        path=str(results.path),
        source=dict(results.metadata[METADATA_RESULTS]),
        config=json.loads(config_json),
        detections=by_frame(channels.DETECTIONS, channels.decode_detections),
        tracks=by_frame(channels.TRACKS, channels.decode_tracks),
        head_raw=by_frame(channels.HEAD_RAW, channels.decode_head),
        head=by_frame(channels.HEAD_FILTERED, channels.decode_head),
        skeleton_raw=by_frame(channels.SKELETON_RAW, channels.decode_skeleton),
        skeleton=by_frame(channels.SKELETON_FILTERED, channels.decode_skeleton),
        ground_truth=results.ground_truth(),
    )


def check_content_id(path, source: dict[str, str], recording: Recording) -> None:
    """Raises DettaError (one line naming ``path``) when the ``detta.results`` metadata ``source`` of the results file
    at ``path`` records another recording's content id than ``recording``'s (files without one are not checked)."""
    recorded = source.get("source_content_id")
    if recorded and recorded != recording.content_id:
        raise DettaError(f"{path}: results of another recording ({source.get('source_recording', '?')}, content id "
                         f"{recorded}), not of {recording.path} (content id {recording.content_id})")


def check_results_source(results: StoredResults, recording: Recording) -> None:
    """Raises DettaError when ``results`` were not computed on ``recording``: its content id
    (:attr:`Recording.content_id`), frame count or the times of its first and last frame differ from what the
    results file's ``detta.results`` metadata records."""
    check_content_id(results.path, results.source, recording)
    info = recording.info
    expected = (str(info.frame_count), str(info.start_ns), str(info.end_ns))
    recorded = tuple(results.source.get(key) for key in ("source_frames", "source_start_ns", "source_end_ns"))
    if recorded != expected:
        raise DettaError(
            f"{results.path}: results of {results.source.get('source_recording', 'another recording')} "
            f"({recorded[0]} frames, {recorded[1]}..{recorded[2]} ns), not of {recording.path} "
            f"({expected[0]} frames, {expected[1]}..{expected[2]} ns)"
        )
