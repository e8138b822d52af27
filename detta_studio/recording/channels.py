"""The project's MCAP channels: topic names, JSON schemas, and conversion between records and JSON messages.

Every ``/detta/...`` channel carries one JSON message per frame, logged at the frame's timestamp, with the frame's
0-based ``frame`` index. Arrays are stored row-wise (one row per person) so a message maps 1:1 onto a record of
:mod:`detta_studio.types`. Angles are radians, positions pixels, as in the records.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from detta_studio.types import JOINT_NAMES, Detections, GroundTruth, HeadOrientation, Skeleton, Tracks, TrackState

# Sensor topics the project writes (readers discover topics by schema, these names are only defaults).
COLOR = "/camera/color"
DEPTH = "/camera/depth"
CALIBRATION = "/camera/calibration"

# Input channels of a recording.
PUBLIC_DETECTIONS = "/detta/public_detections"  # replayed detections, e.g. a MOTChallenge det.txt
GT_TRACKS = "/detta/gt/tracks"
GT_HEAD = "/detta/gt/head"
GT_SKELETON = "/detta/gt/skeleton"
GT_ANNOTATIONS = "/detta/gt/annotations"  # foxglove.ImageAnnotations drawing the ground truth

# Result channels written by the pipeline.
DETECTIONS = "/detta/detections"
TRACKS = "/detta/tracks"
HEAD_RAW = "/detta/head/raw"
HEAD_FILTERED = "/detta/head/filtered"
SKELETON_RAW = "/detta/skeleton/raw"
SKELETON_FILTERED = "/detta/skeleton/filtered"
ANNOTATIONS = "/detta/annotations"  # foxglove.ImageAnnotations drawing the results
ANNOTATED_IMAGE = "/detta/annotated_image"  # foxglove.CompressedImage: the frame with both annotations drawn in

METADATA_RECORDING = "detta.recording"  # str→str: source, fps, camera_height_m, pitch_rad, seed…
METADATA_CONFIG = "detta.config"  # {"json": <the configuration used, as JSON>}

_NUMBER_ROWS = {"type": "array", "items": {"type": "number"}}
_BOOL_ROWS = {"type": "array", "items": {"type": "boolean"}}
_INT_ROWS = {"type": "array", "items": {"type": "integer"}}


def _matrix(columns: int) -> dict:
    return {"type": "array", "items": {"type": "array", "items": {"type": "number"}, "minItems": columns, "maxItems": columns}}


_JOINTS = {"type": "array", "items": {"type": "array", "items": _matrix(2), "minItems": 8, "maxItems": 8}}
_JOINT_ROWS = {"type": "array", "items": {"type": "array", "items": {"type": "number"}, "minItems": 8, "maxItems": 8}}
_JOINT_FLAGS = {"type": "array", "items": {"type": "array", "items": {"type": "boolean"}, "minItems": 8, "maxItems": 8}}
_HEADER = {"frame": {"type": "integer", "description": "0-based frame index"}, "timestamp_ns": {"type": "integer"}}


def _schema(title: str, description: str, properties: dict) -> dict:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": {**_HEADER, **properties},
        "required": ["frame", "timestamp_ns", *properties],
    }


_TRACK_PROPERTIES = {
    "ids": _INT_ROWS,
    "boxes": _matrix(4),
    "age": _INT_ROWS,
    "state": {"type": "array", "items": {"type": "integer", "enum": [s.value for s in TrackState]}},
    "ground_xy": {"anyOf": [_matrix(2), {"type": "null"}]},
    "ground_velocity": {"anyOf": [_matrix(2), {"type": "null"}]},
}
_HEAD_PROPERTIES = {"track_ids": _INT_ROWS, "yaw_rad": _NUMBER_ROWS, "confidence": _NUMBER_ROWS, "predicted": _BOOL_ROWS}
_SKELETON_PROPERTIES = {
    "joint_names": {"type": "array", "items": {"type": "string"}},
    "track_ids": _INT_ROWS,
    "joints_px": _JOINTS,
    "confidence": _JOINT_ROWS,
    "visible": _JOINT_FLAGS,
    "predicted": _BOOL_ROWS,
}

SCHEMAS: dict[str, dict] = {
    "detta.Detections": _schema(
        "detta.Detections",
        "Person detections of one frame: boxes x, y, w, h in pixels, detector scores.",
        {"source": {"type": "string"}, "boxes": _matrix(4), "scores": _NUMBER_ROWS},
    ),
    "detta.Tracks": _schema(
        "detta.Tracks",
        "Tracks of one frame: stable ids, boxes x, y, w, h px, age (frames), state (0 tentative, 1 confirmed, "
        "2 lost), ground-plane position (m) and velocity (m/s) or null.",
        _TRACK_PROPERTIES,
    ),
    "detta.HeadOrientation": _schema(
        "detta.HeadOrientation",
        "Head yaw per track, radians: 0 = looking at the camera, +pi/2 = looking towards the image's right, "
        "pi = facing away. confidence = von Mises kappa (or 1). predicted = filter prediction without observation.",
        _HEAD_PROPERTIES,
    ),
    "detta.Skeleton": _schema(
        "detta.Skeleton",
        "8 upper-body joints per track in image pixels (x, y), order given by joint_names; per-joint confidence "
        "in [0, 1] and visibility.",
        _SKELETON_PROPERTIES,
    ),
    "detta.GroundTruthTracks": _schema(
        "detta.GroundTruthTracks",
        "Ground-truth person boxes (x, y, w, h px) with ids; visibility in [0, 1]; ignore = not scored.",
        {**_TRACK_PROPERTIES, "visibility": _NUMBER_ROWS, "ignore": _BOOL_ROWS},
    ),
    "detta.GroundTruthSkeleton": _schema(
        "detta.GroundTruthSkeleton",
        "Ground-truth joints (pixels) with visibility, and the head segment length (px) PCKh normalises by.",
        {**_SKELETON_PROPERTIES, "head_size_px": _NUMBER_ROWS},
    ),
}

TOPIC_SCHEMAS: dict[str, str] = {
    PUBLIC_DETECTIONS: "detta.Detections",
    DETECTIONS: "detta.Detections",
    TRACKS: "detta.Tracks",
    HEAD_RAW: "detta.HeadOrientation",
    HEAD_FILTERED: "detta.HeadOrientation",
    SKELETON_RAW: "detta.Skeleton",
    SKELETON_FILTERED: "detta.Skeleton",
    GT_TRACKS: "detta.GroundTruthTracks",
    GT_HEAD: "detta.HeadOrientation",
    GT_SKELETON: "detta.GroundTruthSkeleton",
}
"""The schema each project channel uses."""


def _rows(array: np.ndarray | None) -> list | None:
    """Array → nested lists; non-finite floats become null (JSON has no NaN; numpy reads null back as NaN)."""
    if array is None:
        return None
    array = np.asarray(array)
    if array.dtype.kind == "f" and not np.isfinite(array).all():
        return np.where(np.isfinite(array), array, None).tolist()
    return array.tolist()


def _message(frame: int, timestamp_ns: int, **fields: Any) -> dict:
    return {"frame": int(frame), "timestamp_ns": int(timestamp_ns), **fields}


def encode_detections(frame: int, timestamp_ns: int, detections: Detections) -> dict:
    return _message(frame, timestamp_ns, source=detections.source, boxes=_rows(detections.boxes), scores=_rows(detections.scores))


def decode_detections(message: dict) -> Detections:
    return Detections(message["boxes"], message["scores"], message.get("source", ""))


def _track_fields(tracks: Tracks) -> dict:
    return {
        "ids": _rows(tracks.ids),
        "boxes": _rows(tracks.boxes),
        "age": _rows(tracks.age),
        "state": _rows(tracks.state),
        "ground_xy": _rows(tracks.ground_xy),
        "ground_velocity": _rows(tracks.ground_velocity),
    }


def encode_tracks(frame: int, timestamp_ns: int, tracks: Tracks) -> dict:
    return _message(frame, timestamp_ns, **_track_fields(tracks))


def decode_tracks(message: dict) -> Tracks:
    n = len(message["ids"])
    ground_xy = message.get("ground_xy")
    velocity = message.get("ground_velocity")
    return Tracks(
        ids=message["ids"],
        boxes=message["boxes"] if n else np.zeros((0, 4)),
        age=message["age"],
        state=message["state"],
        ground_xy=None if ground_xy is None else (ground_xy if n else np.zeros((0, 2))),
        ground_velocity=None if velocity is None else (velocity if n else np.zeros((0, 2))),
    )


def encode_head(frame: int, timestamp_ns: int, head: HeadOrientation) -> dict:
    return _message(
        frame,
        timestamp_ns,
        track_ids=_rows(head.track_ids),
        yaw_rad=_rows(head.yaw_rad),
        confidence=_rows(head.confidence),
        predicted=_rows(head.predicted),
    )


def decode_head(message: dict) -> HeadOrientation:
    return HeadOrientation(message["track_ids"], message["yaw_rad"], message["confidence"], message.get("predicted"))


def encode_skeleton(frame: int, timestamp_ns: int, skeleton: Skeleton) -> dict:
    return _message(
        frame,
        timestamp_ns,
        joint_names=list(JOINT_NAMES),
        track_ids=_rows(skeleton.track_ids),
        joints_px=_rows(skeleton.joints_px),
        confidence=_rows(skeleton.confidence),
        visible=_rows(skeleton.visible),
        predicted=_rows(skeleton.predicted),
    )


def decode_skeleton(message: dict) -> Skeleton:
    names = message.get("joint_names", list(JOINT_NAMES))
    if list(names) != list(JOINT_NAMES):
        raise ValueError(f"skeleton message: joint_names {names} differ from {list(JOINT_NAMES)}")
    if not message["track_ids"]:
        return Skeleton.empty()
    return Skeleton(
        message["track_ids"], message["joints_px"], message["confidence"], message["visible"], message.get("predicted")
    )


def encode_ground_truth(frame: int, timestamp_ns: int, truth: GroundTruth) -> dict[str, dict]:
    """Encodes one frame's ground truth as messages keyed by topic (only the parts that exist)."""
    messages = {
        GT_TRACKS: _message(
            frame, timestamp_ns, **_track_fields(truth.tracks), visibility=_rows(truth.visibility), ignore=_rows(truth.ignore)
        )
    }
    if truth.head is not None:
        messages[GT_HEAD] = encode_head(frame, timestamp_ns, truth.head)
    if truth.skeleton is not None:
        skeleton = encode_skeleton(frame, timestamp_ns, truth.skeleton)
        sizes = truth.head_size_px if truth.head_size_px is not None else np.full(len(truth.skeleton), np.nan)
        skeleton["head_size_px"] = _rows(sizes)
        messages[GT_SKELETON] = skeleton
    return messages


def decode_ground_truth(tracks_message: dict, head_message: dict | None, skeleton_message: dict | None) -> GroundTruth:
    """Builds one frame's :class:`GroundTruth` from its ``/detta/gt/...`` messages (head and skeleton optional)."""
    skeleton = decode_skeleton(skeleton_message) if skeleton_message else None
    head_size = None
    if skeleton_message:
        head_size = np.array(skeleton_message.get("head_size_px", [None] * len(skeleton)), dtype=np.float64)
    return GroundTruth(
        tracks=decode_tracks(tracks_message),
        visibility=tracks_message.get("visibility", [1.0] * len(tracks_message["ids"])),
        ignore=tracks_message.get("ignore", [False] * len(tracks_message["ids"])),
        head=decode_head(head_message) if head_message else None,
        skeleton=skeleton,
        head_size_px=head_size,
    )


def dumps(message: dict) -> bytes:
    """Serialises a channel message as compact JSON (NaN is not valid JSON: encoders write null instead)."""
    return json.dumps(message, separators=(",", ":"), allow_nan=False).encode()
