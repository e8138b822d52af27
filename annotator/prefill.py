"""Rows to start from instead of an empty frame: a recording's ground-truth channels, or a pipeline run's results.

* ``gt``: the ``/detta/gt/...`` channels of the recording (e.g. a MOTChallenge ``gt.txt`` brought in by
  ``detta import``) — keyframes, source ``import``.
* ``results``: the pipeline's ``/detta/tracks``, ``/detta/head/filtered`` and ``/detta/skeleton/filtered`` of a
  results MCAP (or of the recording itself when it is one), matched to the recording's frames by timestamp —
  suggestions to correct: not keyframes, source ``prefill``. Tentative tracks and boxes entirely outside the
  image are left out; joints the pipeline did not see become occluded (v = 1) where their position is inside the
  image, unlabelled otherwise.
"""

from __future__ import annotations

import numpy as np

from annotator.model import (
    NOT_LABELLED, OCCLUDED, VISIBLE, Annotation, check, checked, from_ground_truth, normalise, wrap_degrees,
)
from detta_studio.errors import DettaError
from detta_studio.recording import channels
from detta_studio.recording.reader import Recording
from detta_studio.types import TrackState

RESULT_TOPICS = (channels.TRACKS, channels.HEAD_FILTERED, channels.SKELETON_FILTERED)


def ground_truth_rows(recording: Recording) -> list[Annotation]:
    """The recording's own ground truth as rows (empty if it has none); DettaError for a row that is not valid."""
    rows = []
    for frame, truth in sorted(recording.ground_truth().items()):
        rows += from_ground_truth(frame, truth, (recording.info.width, recording.info.height))
    info = recording.info
    return checked(rows, info.width, info.height, info.frame_count, f"{recording.path}: ground truth")


def has_results(recording: Recording) -> bool:
    """Whether a recording holds pipeline results (a ``/detta/tracks`` channel)."""
    return recording.has_topic(channels.TRACKS)


def check_results_of(results: Recording, recording: Recording) -> None:
    """Raises DettaError (one line) when ``results`` is a results MCAP computed on another recording than
    ``recording`` (by content id, see :attr:`Recording.content_id`)."""
    from detta_studio.recording.results import METADATA_RESULTS, check_content_id

    if results.path.resolve() != recording.path.resolve():
        check_content_id(results.path, results.metadata.get(METADATA_RESULTS, {}), recording)


def result_rows(results: Recording, recording: Recording) -> list[Annotation]:
    """The pipeline's tracks, filtered head yaw and filtered joints in ``results``, as rows of ``recording``'s
    frames (matched by timestamp). Raises DettaError if ``results`` has no tracks or no frame matches."""
    if not has_results(results):
        raise DettaError(f"{results.path}: no {channels.TRACKS} channel (not a results MCAP of `detta run`)")
    check_results_of(results, recording)
    width, height, frames = recording.info.width, recording.info.height, len(recording)
    by_frame: dict[int, dict] = {}
    for topic in RESULT_TOPICS:
        if not results.has_topic(topic):
            continue
        for message in results.json_messages(topic):
            frame = recording.frame_index_at(int(message["timestamp_ns"]))
            if frame >= 0:
                by_frame.setdefault(frame, {})[topic] = message
    if not by_frame:
        raise DettaError(f"{results.path}: no message matches a frame of {recording.path} by timestamp")
    rows = []
    for frame, messages in sorted(by_frame.items()):
        if channels.TRACKS not in messages:
            continue
        try:
            tracks = channels.decode_tracks(messages[channels.TRACKS])
            head = channels.decode_head(messages[channels.HEAD_FILTERED]) if channels.HEAD_FILTERED in messages else None
            skeleton = channels.decode_skeleton(messages[channels.SKELETON_FILTERED]) if channels.SKELETON_FILTERED in messages else None
        except (KeyError, ValueError, TypeError) as error:
            raise DettaError(f"{results.path}: frame {frame}: bad result message ({error})") from None
        yaws = {} if head is None else {int(i): wrap_degrees(np.degrees(y)) for i, y in zip(head.track_ids, head.yaw_rad)}
        joints = {}
        if skeleton is not None:
            inside = (np.isfinite(skeleton.joints_px).all(axis=2) & (skeleton.joints_px[..., 0] >= 0)
                      & (skeleton.joints_px[..., 0] <= width) & (skeleton.joints_px[..., 1] >= 0) & (skeleton.joints_px[..., 1] <= height))
            codes = np.where(inside, np.where(skeleton.visible, VISIBLE, OCCLUDED), NOT_LABELLED)
            for track_id, xy, code in zip(skeleton.track_ids, skeleton.joints_px, codes):
                joints[int(track_id)] = tuple((float(x), float(y), int(c)) if c else (0.0, 0.0, 0) for (x, y), c in zip(xy, code))
        for track_id, box, state in zip(tracks.ids, tracks.boxes, tracks.state):
            if state == TrackState.TENTATIVE:
                continue
            row = normalise(Annotation(frame, int(track_id), tuple(float(v) for v in box), yaws.get(int(track_id)),
                                       joints.get(int(track_id)), keyframe=False, source="prefill"))
            if not check(row, width, height, frames):
                rows.append(row)
    return rows
