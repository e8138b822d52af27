"""Ground truth in and out: MOTChallenge ``gt.txt``, COCO keypoints, PoseTrack-style JSON, the project's own JSON,
and the ``/detta/gt/...`` channels of an MCAP recording.

Every format uses 0-based frame indices of the recording except MOTChallenge (1-based, as the format says).
Field by field (README, section "Annotation files", says the same for readers of the files):

* ``mot`` — ``frame,id,left,top,width,height,conf,-1,-1,-1``; ``conf`` 1 = scored, 0 = ignore. Boxes only;
  read back with :func:`detta_studio.recording.motchallenge.read_ground_truth`.
* ``coco`` — COCO keypoints: one image per frame (``id`` = frame + 1, plus ``frame_index`` and ``timestamp_ns``),
  one category ``person`` whose ``keypoints`` are the 8 names of :data:`JOINT_NAMES` and ``skeleton`` the bones
  (1-based), annotations with ``track_id``, ``bbox`` ``[x, y, w, h]``, ``keypoints`` 8 × ``x, y, v`` (v: 0 not
  labelled, 1 occluded, 2 visible; all zero when the person has no skeleton), ``num_keypoints``, ``iscrowd``
  (1 = not to be scored, as COCO tools read it), and three fields
  of ours: ``head_yaw_deg`` (degrees, project convention, or null), ``head_size_px`` (the crown-to-neck segment
  PCKh normalises by, :func:`annotator.model.head_size_px`, or null) and ``ignore`` (0/1).
* ``posetrack`` — the COCO layout as PoseTrack 2018 writes it: images add ``vid_id``, ``frame_id``
  (= frame index), ``nframes`` and ``is_labeled``; annotations add ``bbox_head``, a square around the head joint
  whose diagonal × 0.6 is ``head_size_px`` (PoseTrack's PCKh rule).
* ``json`` — ``{"format": "detta.annotations", "format_version": 1, "recording": {...}, "joint_names": [...],
  "annotations": [{"frame", "timestamp_ns", "track_id", "box", "head_yaw_deg", "joints", "ignore", "keyframe",
  "source"}]}``: everything the annotation store holds, ``joints`` as 8 × ``[x, y, v]`` or null. ``recording``
  names the recording (``name``, ``frames``, ``width``, ``height``, ``fps`` and its ``content_id``); a file whose
  content id is not the recording's is refused.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from annotator.model import NOT_LABELLED, Annotation, checked, from_ground_truth, ground_truth, head_size_px, normalise
from detta_studio.errors import DettaError
from detta_studio.files import atomic_output, check_input_file, check_output
from detta_studio.recording import channels, motchallenge
from detta_studio.recording.annotations import ground_truth_annotations
from detta_studio.recording.reader import Recording
from detta_studio.recording.writer import McapWriter
from detta_studio.types import JOINT_NAMES, SKELETON_EDGES

JSON_FORMAT = "detta.annotations"
JSON_FORMAT_VERSION = 1
GROUND_TRUTH_TOPICS = (channels.GT_TRACKS, channels.GT_HEAD, channels.GT_SKELETON, channels.GT_ANNOTATIONS)
METADATA_GROUND_TRUTH = "detta.ground_truth"
_POSETRACK_HEAD_RULE = 0.6  # PoseTrack / MPII: head size = 0.6 × the head box's diagonal


@dataclass(frozen=True)
class RecordingFacts:
    """What the files say about their recording: name, frames, image size (px), frame rate, frame times (ns), the
    frames' image files (relative paths) where they were written out, else None, and the recording's content id
    (:attr:`Recording.content_id`; "" where unknown)."""

    name: str
    frames: int
    width: int
    height: int
    fps: float
    timestamps_ns: np.ndarray
    image_names: tuple[str, ...] | None = None
    content_id: str = ""

    @classmethod
    def of(cls, recording: Recording) -> RecordingFacts:
        info = recording.info
        return cls(recording.path.name, info.frame_count, info.width, info.height, info.fps, recording.timestamps_ns,
                   content_id=recording.content_id)

    @property
    def stem(self) -> str:
        return Path(self.name).stem

    def image_name(self, frame: int) -> str:
        """The ``file_name`` of a frame in COCO-style files: where it was written, else ``<stem>/<frame>.jpg``."""
        return self.image_names[frame] if self.image_names else f"{self.stem}/{frame:06d}.jpg"


def write_frame_images(recording: Recording, folder: str | os.PathLike) -> tuple[str, ...]:
    """Writes every frame as an image file under ``folder/<stem>/`` (JPEG/PNG bytes as the recording holds them, raw
    frames encoded to JPEG) so COCO-style files can point at them; returns each frame's path relative to ``folder``."""
    from annotator.images import FrameImages

    images = FrameImages(recording, cache_bytes=64 << 20)
    names = []
    for frame in range(len(images)):
        data, media = images.get(frame)
        name = f"{recording.path.stem}/{frame:06d}.{'png' if media == 'image/png' else 'jpg'}"
        with atomic_output(Path(folder) / name) as temporary:
            temporary.write_bytes(data)
        names.append(name)
    return tuple(names)


def _number(value: float) -> str:
    return f"{value:.10g}"


# -- writers ------------------------------------------------------------------------------------------------------
def mot_text(rows: list[Annotation], facts: RecordingFacts) -> str:
    """MOTChallenge ground truth: one line per row, 1-based frames, ``conf`` 0 for ignored rows."""
    lines = [f"{r.frame + 1},{r.track_id},{','.join(_number(v) for v in r.box)},{0 if r.ignore else 1},-1,-1,-1\n"
             for r in sorted(rows, key=lambda r: (r.frame, r.track_id))]
    return "".join(lines)


def _category() -> dict:
    return {"id": 1, "name": "person", "supercategory": "person", "keypoints": list(JOINT_NAMES),
            "skeleton": [[a + 1, b + 1] for a, b in SKELETON_EDGES]}


def _keypoints(row: Annotation) -> list[float]:
    if row.joints is None:
        return [0.0] * (3 * len(JOINT_NAMES))
    return [value for x, y, v in row.joints for value in (x, y, v)]


def _coco_annotation(number: int, row: Annotation) -> dict:
    size = head_size_px(row.joints)
    return {
        "id": number,
        "image_id": row.frame + 1,
        "category_id": 1,
        "track_id": row.track_id,
        "bbox": list(row.box),
        "area": row.box[2] * row.box[3],
        "iscrowd": int(row.ignore),  # what COCO tools skip; ``ignore`` says the same
        "keypoints": _keypoints(row),
        "num_keypoints": 0 if row.joints is None else sum(1 for _, _, v in row.joints if v != NOT_LABELLED),
        "head_yaw_deg": row.head_yaw_deg,
        "head_size_px": None if math.isnan(size) else size,
        "ignore": int(row.ignore),
    }


def coco_document(rows: list[Annotation], facts: RecordingFacts, posetrack: bool = False) -> dict:
    """COCO keypoints (or, with ``posetrack``, PoseTrack 2018-style) document of the rows."""
    rows = sorted(rows, key=lambda r: (r.frame, r.track_id))
    labelled = {r.frame for r in rows}
    images = []
    for frame in range(facts.frames):
        image = {"id": frame + 1, "frame_index": frame, "timestamp_ns": int(facts.timestamps_ns[frame]),
                 "file_name": facts.image_name(frame), "width": facts.width, "height": facts.height}
        if posetrack:
            image.update({"vid_id": facts.stem, "frame_id": frame, "nframes": facts.frames, "is_labeled": frame in labelled})
        images.append(image)
    annotations = []
    for number, row in enumerate(rows, 1):
        annotation = _coco_annotation(number, row)
        if posetrack:
            annotation["bbox_head"] = _head_box(row)
        annotations.append(annotation)
    info = {"description": f"DetTA Studio annotations of {facts.name}", "recording": facts.name, "frames": facts.frames,
            "fps": facts.fps, "head_yaw": "degrees; 0 = looking at the camera, +90 = towards the image's right, 180 = away",
            "head_size_px": "crown-to-neck segment in pixels, 1.65 x the head-to-neck distance (the PCKh normaliser)"}
    return {"info": info, "images": images, "annotations": annotations, "categories": [_category()]}


def _head_box(row: Annotation) -> list[float] | None:
    """A square head box centred on the head joint whose diagonal × 0.6 is the head size, or None."""
    size = head_size_px(row.joints)
    if math.isnan(size):
        return None
    side = size / (_POSETRACK_HEAD_RULE * math.sqrt(2.0))
    x, y, _ = row.joints[0]
    return [x - side / 2, y - side / 2, side, side]


def json_document(rows: list[Annotation], facts: RecordingFacts) -> dict:
    """The project's own annotation document: every field of every row."""
    return {
        "format": JSON_FORMAT,
        "format_version": JSON_FORMAT_VERSION,
        "recording": {"name": facts.name, "frames": facts.frames, "width": facts.width, "height": facts.height, "fps": facts.fps,
                      **({"content_id": facts.content_id} if facts.content_id else {})},
        "joint_names": list(JOINT_NAMES),
        "conventions": {
            "frame": "0-based frame index", "box": "x, y, w, h in pixels (top-left corner, size)",
            "head_yaw_deg": "degrees in (-180, 180]; 0 = looking at the camera, +90 = towards the image's right, 180 = away",
            "joints": "8 x [x, y, v] in pixels, v: 0 not labelled, 1 occluded, 2 visible; null = no skeleton",
            "ignore": "true = not scored", "keyframe": "set by a person or imported (interpolation fills between keyframes)",
        },
        "annotations": [
            {"frame": r.frame, "timestamp_ns": int(facts.timestamps_ns[r.frame]), "track_id": r.track_id, **r.content()}
            for r in sorted(rows, key=lambda r: (r.frame, r.track_id))
        ],
    }


EXPORTERS: dict[str, Callable[[list[Annotation], RecordingFacts], str]] = {
    "mot": mot_text,
    "coco": lambda rows, facts: json.dumps(coco_document(rows, facts), allow_nan=False),
    "posetrack": lambda rows, facts: json.dumps(coco_document(rows, facts, posetrack=True), allow_nan=False),
    "json": lambda rows, facts: json.dumps(json_document(rows, facts), indent=1, allow_nan=False),
}
"""Format name → function giving the file's text."""


def export_rows(rows: list[Annotation], facts: RecordingFacts, fmt: str, out: str | os.PathLike) -> None:
    """Writes rows in ``fmt`` (one of :data:`EXPORTERS`) to ``out`` atomically."""
    if fmt not in EXPORTERS:
        raise DettaError(f"format {fmt!r}: expected one of {', '.join(EXPORTERS)}")
    try:
        text = EXPORTERS[fmt](rows, facts)
    except ValueError as error:  # json.dumps(allow_nan=False): a value JSON cannot hold
        raise DettaError(f"{out}: cannot write {fmt}: {error}") from None
    with atomic_output(out) as temporary:
        temporary.write_text(text)


# -- readers ------------------------------------------------------------------------------------------------------
def read_mot(path: Path, facts: RecordingFacts) -> list[Annotation]:
    rows = []
    for frame, truth in sorted(motchallenge.read_ground_truth(path).items()):
        rows += from_ground_truth(frame, truth, (facts.width, facts.height))
    return rows


def _field(entry: dict, name: str, where: str, kind: type | tuple[type, ...], required: bool = True):
    if name not in entry or entry[name] is None:
        if required:
            raise DettaError(f"{where}.{name}: missing")
        return None
    value = entry[name]
    if isinstance(value, bool) and kind is not bool or not isinstance(value, kind):
        raise DettaError(f"{where}.{name}: expected {getattr(kind, '__name__', 'a number')}, got {json.dumps(value)[:40]}")
    return value


def _numbers(value, count: int, where: str) -> list[float]:
    if not isinstance(value, list) or len(value) != count or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise DettaError(f"{where}: expected a list of {count} numbers, got {json.dumps(value)[:60]}")
    return [float(v) for v in value]


def _joints_from_flat(values: list[float], where: str) -> tuple | None:
    joints = []
    for index in range(len(JOINT_NAMES)):
        x, y, v = values[3 * index : 3 * index + 3]
        if v not in (0, 1, 2):
            raise DettaError(f"{where}[{3 * index + 2}]: visibility of {JOINT_NAMES[index]} is {v:g}, not 0, 1 or 2")
        joints.append((x, y, int(v)))
    return tuple(joints)


def _joint_order(categories: list, where: str) -> list[int]:
    """Where each of our 8 joints sits in the file's keypoint list (files may order the names differently)."""
    people = [c for c in categories if isinstance(c, dict) and c.get("keypoints")]
    if len(people) != 1:
        raise DettaError(f"{where}: expected one category with keypoints, found {len(people)}")
    names = people[0]["keypoints"]
    if not isinstance(names, list) or sorted(map(str, names)) != sorted(JOINT_NAMES):
        raise DettaError(f"{where}.keypoints: expected the 8 joints {', '.join(JOINT_NAMES)}, got {names}")
    return [names.index(name) for name in JOINT_NAMES]


def read_coco(path: Path, facts: RecordingFacts) -> list[Annotation]:
    """COCO keypoints or PoseTrack-style JSON (as :func:`coco_document` writes them)."""
    document = _load_json(path)
    for key in ("images", "annotations", "categories"):
        if not isinstance(document.get(key), list):
            raise DettaError(f"{path}: {key}: missing or not a list")
    order = _joint_order(document["categories"], f"{path}: categories")
    frames = {}
    for index, image in enumerate(document["images"]):
        where = f"{path}: images[{index}]"
        if not isinstance(image, dict):
            raise DettaError(f"{where}: not an object")
        frames[_field(image, "id", where, int)] = _field(image, "frame_index", where, int)
        for name, expected in (("width", facts.width), ("height", facts.height)):
            if name in image and image[name] != expected:
                raise DettaError(f"{where}.{name}: {image[name]}, but the recording's images are {facts.width}x{facts.height}")
    rows = []
    for index, entry in enumerate(document["annotations"]):
        where = f"{path}: annotations[{index}]"
        if not isinstance(entry, dict):
            raise DettaError(f"{where}: not an object")
        image_id = _field(entry, "image_id", where, int)
        if image_id not in frames:
            raise DettaError(f"{where}.image_id: {image_id} is not in images")
        joints = None
        if entry.get("keypoints"):
            flat = _numbers(entry["keypoints"], 3 * len(JOINT_NAMES), f"{where}.keypoints")
            in_file_order = _joints_from_flat(flat, f"{where}.keypoints")
            joints = tuple(in_file_order[i] for i in order)
        yaw = _field(entry, "head_yaw_deg", where, (int, float), required=False)
        rows.append(normalise(Annotation(
            frame=frames[image_id], track_id=_field(entry, "track_id", where, int),
            box=tuple(_numbers(entry.get("bbox"), 4, f"{where}.bbox")),
            head_yaw_deg=None if yaw is None else float(yaw), joints=joints,
            ignore=bool(entry.get("ignore", 0)) or bool(entry.get("iscrowd", 0)), keyframe=True, source="import",
        )))
    return rows


def read_json(path: Path, facts: RecordingFacts) -> list[Annotation]:
    """The project's own annotation document (:func:`json_document`)."""
    document = _load_json(path)
    if document.get("format") != JSON_FORMAT:
        raise DettaError(f"{path}: format: expected {JSON_FORMAT!r}, got {document.get('format')!r}")
    if document.get("format_version") != JSON_FORMAT_VERSION:
        raise DettaError(f"{path}: format_version: expected {JSON_FORMAT_VERSION}, got {document.get('format_version')!r}")
    if document.get("joint_names", list(JOINT_NAMES)) != list(JOINT_NAMES):
        raise DettaError(f"{path}: joint_names: expected {list(JOINT_NAMES)}")
    recording = document.get("recording") or {}
    for name, expected in (("width", facts.width), ("height", facts.height)):
        if name in recording and recording[name] != expected:
            raise DettaError(f"{path}: recording.{name}: {recording[name]}, but the recording's images are {facts.width}x{facts.height}")
    if recording.get("content_id") and facts.content_id and recording["content_id"] != facts.content_id:
        raise DettaError(f"{path}: recording.content_id: {recording['content_id']}, but the recording's is {facts.content_id} "
                         "(annotations of another recording)")
    if not isinstance(document.get("annotations"), list):
        raise DettaError(f"{path}: annotations: missing or not a list")
    rows = []
    for index, entry in enumerate(document["annotations"]):
        where = f"{path}: annotations[{index}]"
        if not isinstance(entry, dict):
            raise DettaError(f"{where}: not an object")
        joints = None
        if entry.get("joints") is not None:
            if not isinstance(entry["joints"], list) or len(entry["joints"]) != len(JOINT_NAMES):
                raise DettaError(f"{where}.joints: expected {len(JOINT_NAMES)} joints of [x, y, v]")
            flat = [v for i, joint in enumerate(entry["joints"]) for v in _numbers(joint, 3, f"{where}.joints[{i}]")]
            joints = _joints_from_flat(flat, f"{where}.joints")
        yaw = _field(entry, "head_yaw_deg", where, (int, float), required=False)
        rows.append(normalise(Annotation(
            frame=_field(entry, "frame", where, int), track_id=_field(entry, "track_id", where, int),
            box=tuple(_numbers(entry.get("box"), 4, f"{where}.box")), head_yaw_deg=None if yaw is None else float(yaw),
            joints=joints, ignore=bool(entry.get("ignore", False)), keyframe=bool(entry.get("keyframe", True)),
            source=str(entry.get("source", "import")),
        )))
    return rows


def _load_json(path: Path) -> dict:
    try:
        document = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError) as error:
        raise DettaError(f"{path}: cannot read ({error})") from None
    except json.JSONDecodeError as error:
        raise DettaError(f"{path}: not JSON ({error})") from None
    if not isinstance(document, dict):
        raise DettaError(f"{path}: expected a JSON object at the top")
    return document


IMPORTERS: dict[str, Callable[[Path, RecordingFacts], list[Annotation]]] = {
    "mot": read_mot,
    "coco": read_coco,
    "posetrack": read_coco,
    "json": read_json,
}
"""Format name → reader giving rows (not yet checked against the recording)."""


def detect_format(path: str | os.PathLike) -> str:
    """The format of an annotation file from its content: ``json`` (ours), ``posetrack``, ``coco`` or ``mot``."""
    path = check_input_file(path, "annotation file")
    with open(path, "rb") as stream:
        head = stream.read(1 << 16).lstrip()
    if not head.startswith(b"{"):
        return "mot"
    document = _load_json(path)
    if document.get("format") == JSON_FORMAT:
        return "json"
    images = document.get("images")
    if isinstance(images, list) and images and isinstance(images[0], dict) and "vid_id" in images[0]:
        return "posetrack"
    if "annotations" in document and "categories" in document:
        return "coco"
    raise DettaError(f"{path}: a JSON file, but neither {JSON_FORMAT!r}, COCO nor PoseTrack (no images/annotations/categories)")


def import_rows(path: str | os.PathLike, facts: RecordingFacts, fmt: str | None = None) -> list[Annotation]:
    """Reads an annotation file (format detected unless given) into rows checked against the recording."""
    path = Path(path)
    fmt = fmt or detect_format(path)
    if fmt not in IMPORTERS:
        raise DettaError(f"format {fmt!r}: expected one of {', '.join(IMPORTERS)}")
    check_input_file(path, "annotation file")
    return checked(IMPORTERS[fmt](path, facts), facts.width, facts.height, facts.frames, str(path))


def is_database(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a SQLite file (an annotation database) rather than an annotation file."""
    with open(path, "rb") as stream:
        return stream.read(16) == b"SQLite format 3\x00"


def read_annotations(recording: Recording, path: str | os.PathLike, fmt: str = "auto") -> list[Annotation]:
    """The rows of ``recording``'s annotations in ``path``: an annotation database (``fmt`` ``db``) or a file (one of
    :data:`IMPORTERS`); ``auto`` = from the content. Refuses (:class:`DettaError`) a database or ``json`` file made
    for another recording, and rows that do not fit it."""
    from annotator.store import AnnotationStore, RecordingIdentity

    path = check_input_file(path, "annotation file or database")
    if fmt == "db" or (fmt == "auto" and is_database(path)):
        with AnnotationStore(path, RecordingIdentity.of(recording)) as store:
            return store.all()
    return import_rows(path, RecordingFacts.of(recording), None if fmt == "auto" else fmt)


# -- the MCAP's ground-truth channels -----------------------------------------------------------------------------
def write_ground_truth(recording: Recording, rows: list[Annotation], out: str | os.PathLike, config: dict) -> int:
    """Writes a copy of ``recording`` to ``out`` whose ``/detta/gt/...`` channels hold ``rows`` (one message per
    frame on ``/detta/gt/tracks``, and on ``/detta/gt/head`` / ``/detta/gt/skeleton`` for frames where someone has
    a yaw / joints), with ``/detta/gt/annotations`` drawing them for Foxglove and Rerun. Every other channel and
    the metadata are copied unchanged (earlier ground truth is replaced). ``config`` (how the rows were made) goes
    into the metadata. Returns the number of frames written."""
    check_output(out, [recording.path])
    by_frame: dict[int, list[Annotation]] = {}
    for row in rows:
        by_frame.setdefault(row.frame, []).append(row)
    topics = [t for t in recording.topics if t not in GROUND_TRUTH_TOPICS and t != recording.image_topic]
    copied = 0
    with McapWriter(out) as writer:
        for name, values in recording.metadata.items():
            if name not in (channels.METADATA_CONFIG, METADATA_GROUND_TRUTH):
                writer.write_metadata(name, values)
        writer.write_config(config)
        writer.write_metadata(METADATA_GROUND_TRUTH, {"rows": len(rows), "frames_with_rows": len(by_frame)})
        # The camera frames in frame order (frame i of the copy is frame i of the recording, whatever the
        # timestamps), each with its ground truth; then every other channel, unchanged.
        for frame, schema, channel, message in recording.image_records():
            writer.copy_message(schema, channel, message)
            t = int(message.log_time)
            truth = ground_truth(by_frame.get(frame, []))
            for topic, payload in channels.encode_ground_truth(frame, t, truth).items():
                writer.write_json(topic, t, payload)
            writer.write_annotations(channels.GT_ANNOTATIONS, t, ground_truth_annotations(t, truth))
            copied += 1
        for schema, channel, message in recording.raw_messages(topics):
            writer.copy_message(schema, channel, message)
    return copied
