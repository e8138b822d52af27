"""The annotation record: one person (track id) in one frame, and its conversion to and from :class:`GroundTruth`.

Units and conventions are the project's (:mod:`detta_studio.types`): boxes ``x, y, w, h`` in pixels, image origin
at the top-left corner of the top-left pixel. Head yaw is stored in **degrees** here (the annotation files and the
UI are edges of the project), in (-180, 180], with the project's convention (0 = looking at the camera, +90 =
looking towards the image's right, 180 = facing away); :class:`GroundTruth` carries radians.

Joints are the 8 of :data:`JOINT_NAMES` as ``(x, y, v)`` with the COCO visibility code ``v``: 0 = not labelled
(``x, y`` meaningless, written as 0, 0), 1 = labelled but occluded (the position is the annotator's estimate),
2 = labelled and visible. Joints whose codes are all 0 are stored as ``None`` (no skeleton).

The head joint is the centre of the head, the neck is where the neck meets the shoulders (as the synthetic scene
places them). The PCKh head size of a person is the crown-to-neck segment, estimated from those two joints
(:func:`head_size_px`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from detta_studio.errors import DettaError
from detta_studio.geometry import wrap_angle
from detta_studio.types import JOINT_NAMES, GroundTruth, HeadOrientation, Skeleton, Tracks, TrackState

NOT_LABELLED, OCCLUDED, VISIBLE = 0, 1, 2
"""COCO joint visibility codes."""

CROWN_TO_NECK_PER_HEAD_TO_NECK = 1.65
"""Crown-to-neck distance over head-centre-to-neck distance, measured on the synthetic scene's exact ground truth
(median 1.65, 5–95 %: 1.62–1.67, 242 people-frames of `detta synth --duration 4`): the factor that turns the two
annotated joints into the head segment PCKh normalises by, the same segment the synthetic scene reports."""

MAX_TRACK_ID = 2**53 - 1
"""Largest track id (the largest integer a browser's JavaScript number holds exactly)."""

BOX_LIMIT_IMAGES = 10
"""Box values (x, y, w, h) may reach this many image sizes (the larger of width and height) from the origin: a box
may stick out of the image, but not by so much that its area overflows in exports."""

SOURCES = ("manual", "import", "prefill", "interpolated")
"""Where a row came from: drawn by a person, imported ground truth, pipeline results, filled between keyframes."""

Joint = tuple[float, float, int]


@dataclass(frozen=True)
class Annotation:
    """One person in one frame.

    ``frame``: 0-based frame index. ``track_id``: >= 0. ``box``: ``(x, y, w, h)`` px. ``head_yaw_deg``: degrees
    in (-180, 180] or None (not annotated). ``joints``: 8 × ``(x, y, v)`` (px, COCO code) or None.
    ``ignore``: not to be scored (MOTChallenge ``conf == 0``). ``keyframe``: set by a person or imported; filling
    between keyframes never overwrites one. ``source``: one of :data:`SOURCES`. ``version``: the id of the edit
    that wrote the row (0 = not stored yet); every write gets a new, larger one.
    """

    frame: int
    track_id: int
    box: tuple[float, float, float, float]
    head_yaw_deg: float | None = None
    joints: tuple[Joint, ...] | None = None
    ignore: bool = False
    keyframe: bool = True
    source: str = "manual"
    version: int = 0

    @property
    def key(self) -> tuple[int, int]:
        return self.frame, self.track_id

    def content(self) -> dict:
        """The row's data without its place and version (what the edit log stores)."""
        return {
            "box": list(self.box),
            "head_yaw_deg": self.head_yaw_deg,
            "joints": None if self.joints is None else [list(j) for j in self.joints],
            "ignore": self.ignore,
            "keyframe": self.keyframe,
            "source": self.source,
        }

    def to_json(self) -> dict:
        return {"frame": self.frame, "track_id": self.track_id, **self.content(), "version": self.version}

    @classmethod
    def from_content(cls, frame: int, track_id: int, content: dict, version: int = 0) -> Annotation:
        joints = content.get("joints")
        return cls(
            frame=int(frame),
            track_id=int(track_id),
            box=tuple(float(v) for v in content["box"]),
            head_yaw_deg=None if content.get("head_yaw_deg") is None else float(content["head_yaw_deg"]),
            joints=None if joints is None else tuple((float(x), float(y), int(v)) for x, y, v in joints),
            ignore=bool(content.get("ignore", False)),
            keyframe=bool(content.get("keyframe", True)),
            source=str(content.get("source", "manual")),
            version=int(version),
        )


@dataclass(frozen=True)
class Problem:
    """One thing wrong with an annotation: where (``loc``, a path of field names and indices) and what."""

    loc: tuple[str | int, ...]
    message: str

    def __str__(self) -> str:
        place = ".".join(str(part) for part in self.loc)
        return f"{place}: {self.message}" if place else self.message


def normalise(annotation: Annotation) -> Annotation:
    """The canonical form of a row: yaw -180 as 180, unlabelled joints at (0, 0), all-unlabelled joints as None."""
    yaw = annotation.head_yaw_deg
    if yaw is not None and yaw == -180.0:
        yaw = 180.0
    joints = annotation.joints
    if joints is not None:
        joints = tuple((0.0, 0.0, 0) if int(v) == NOT_LABELLED else (float(x), float(y), int(v)) for x, y, v in joints)
        if all(v == NOT_LABELLED for _, _, v in joints):
            joints = None
    return replace(annotation, head_yaw_deg=yaw, joints=joints)


def check(annotation: Annotation, width: int, height: int, frames: int) -> list[Problem]:
    """Everything wrong with a row for a recording of ``frames`` frames of ``width`` × ``height`` px (empty = fine).

    Checks: frame in range; track id in 0..:data:`MAX_TRACK_ID`; the box finite, of positive size, within
    :data:`BOX_LIMIT_IMAGES` image sizes of the origin and overlapping the image; the yaw finite in [-180, 180];
    exactly 8 joints of 3 values, each finite, inside the image (0 <= x <= width, 0 <= y <= height) and with a
    visibility code 0, 1 or 2; a known source.
    """
    problems = []
    if not 0 <= annotation.frame < frames:
        problems.append(Problem(("frame",), f"frame {annotation.frame} out of range (0..{frames - 1})"))
    if not 0 <= annotation.track_id <= MAX_TRACK_ID:
        problems.append(Problem(("track_id",), f"track id {annotation.track_id} out of range (0..{MAX_TRACK_ID})"))
    box = annotation.box
    if len(box) != 4:
        problems.append(Problem(("box",), f"expected 4 values x, y, w, h, got {len(box)}"))
    elif not all(math.isfinite(v) for v in box):
        problems.append(Problem(("box",), "values must be finite numbers"))
    elif box[2] <= 0 or box[3] <= 0:
        problems.append(Problem(("box",), f"width and height must be positive (got {box[2]:g} x {box[3]:g})"))
    elif max(abs(v) for v in box) > BOX_LIMIT_IMAGES * max(width, height):
        problems.append(Problem(("box",), f"values must lie within ±{BOX_LIMIT_IMAGES * max(width, height)} px "
                                          f"({BOX_LIMIT_IMAGES}× the image), got {', '.join(f'{v:g}' for v in box)}"))
    elif box[0] >= width or box[1] >= height or box[0] + box[2] <= 0 or box[1] + box[3] <= 0:
        problems.append(Problem(("box",), f"box {[round(v, 2) for v in box]} lies outside the {width}x{height} image"))
    yaw = annotation.head_yaw_deg
    if yaw is not None and not (math.isfinite(yaw) and -180.0 <= yaw <= 180.0):
        problems.append(Problem(("head_yaw_deg",), f"{yaw} is not a finite angle in [-180, 180] degrees"))
    if annotation.joints is not None:
        if len(annotation.joints) != len(JOINT_NAMES):
            problems.append(Problem(("joints",), f"expected {len(JOINT_NAMES)} joints ({', '.join(JOINT_NAMES)}), got {len(annotation.joints)}"))
        else:
            for index, joint in enumerate(annotation.joints):
                problems += _check_joint(index, joint, width, height)
    if annotation.source not in SOURCES:
        problems.append(Problem(("source",), f"{annotation.source!r} is not one of {', '.join(SOURCES)}"))
    return problems


def checked(rows: list[Annotation], width: int, height: int, frames: int, where: str) -> list[Annotation]:
    """``rows`` unchanged if every one passes :func:`check`; else DettaError naming ``where`` (a file), the row and
    the first problem. Two rows for the same (frame, track id) are an error too."""
    seen = set()
    for row in rows:
        problems = check(row, width, height, frames)
        if problems:
            raise DettaError(f"{where}: frame {row.frame}, track {row.track_id}: {problems[0]}")
        if row.key in seen:
            raise DettaError(f"{where}: frame {row.frame}: track {row.track_id} appears twice")
        seen.add(row.key)
    return rows


def _check_joint(index: int, joint: tuple, width: int, height: int) -> list[Problem]:
    name = JOINT_NAMES[index]
    if len(joint) != 3:
        return [Problem(("joints", index), f"{name}: expected 3 values x, y, v, got {len(joint)}")]
    x, y, v = joint
    if v not in (NOT_LABELLED, OCCLUDED, VISIBLE):
        return [Problem(("joints", index, 2), f"{name}: visibility {v} is not 0 (not labelled), 1 (occluded) or 2 (visible)")]
    if not (math.isfinite(x) and math.isfinite(y)):
        return [Problem(("joints", index), f"{name}: coordinates must be finite numbers")]
    if v != NOT_LABELLED and not (0.0 <= x <= width and 0.0 <= y <= height):
        return [Problem(("joints", index), f"{name} at ({x:g}, {y:g}) lies outside the {width}x{height} image")]
    return []


def head_size_px(joints: tuple[Joint, ...] | None) -> float:
    """The PCKh head size of a person (px): the crown-to-neck segment, :data:`CROWN_TO_NECK_PER_HEAD_TO_NECK` × the
    head-to-neck distance; NaN unless both joints are labelled."""
    if joints is None or joints[0][2] == NOT_LABELLED or joints[1][2] == NOT_LABELLED:
        return math.nan
    return CROWN_TO_NECK_PER_HEAD_TO_NECK * math.hypot(joints[0][0] - joints[1][0], joints[0][1] - joints[1][1])


def wrap_degrees(yaw_deg: float) -> float:
    """An angle in degrees wrapped to (-180, 180]."""
    return float(np.degrees(wrap_angle(np.radians(yaw_deg))))


def ground_truth(rows: list[Annotation]) -> GroundTruth:
    """One frame's rows → :class:`GroundTruth` (radians; joints with ``v == 0`` become NaN, ``visible`` is
    ``v == 2``, ``confidence`` is 1 for labelled joints and 0 otherwise; ``visibility`` 1)."""
    rows = sorted(rows, key=lambda r: r.track_id)
    n = len(rows)
    tracks = Tracks(
        ids=np.array([r.track_id for r in rows], np.int64),
        boxes=np.array([r.box for r in rows], np.float64).reshape(n, 4),
        age=np.zeros(n, np.int64),
        state=np.full(n, TrackState.CONFIRMED, np.int8),
    )
    with_head = [r for r in rows if r.head_yaw_deg is not None]
    head = None
    if with_head:
        head = HeadOrientation(
            [r.track_id for r in with_head], np.radians([r.head_yaw_deg for r in with_head]), np.ones(len(with_head))
        )
    with_joints = [r for r in rows if r.joints is not None]
    skeleton, sizes = None, None
    if with_joints:
        codes = np.array([[v for _, _, v in r.joints] for r in with_joints], np.int64)
        xy = np.array([[(x, y) for x, y, _ in r.joints] for r in with_joints], np.float64)
        xy[codes == NOT_LABELLED] = np.nan
        skeleton = Skeleton([r.track_id for r in with_joints], xy, (codes != NOT_LABELLED).astype(np.float64), codes == VISIBLE)
        sizes = np.array([head_size_px(r.joints) for r in with_joints])
    return GroundTruth(tracks, np.ones(n), np.array([r.ignore for r in rows], bool), head, skeleton, sizes)


def from_ground_truth(frame: int, truth: GroundTruth, size: tuple[int, int], source: str = "import",
                      keyframe: bool = True) -> list[Annotation]:
    """One frame's :class:`GroundTruth` → rows (the inverse of :func:`ground_truth`): yaw in degrees; a joint is
    ``v = 2`` where visible, 1 where not visible but with confidence > 0 and a position inside the ``size``
    (width, height) image, else 0 (a row cannot hold a joint outside the image)."""
    width, height = size
    yaws = {}
    if truth.head is not None:
        yaws = {int(i): wrap_degrees(np.degrees(y)) for i, y in zip(truth.head.track_ids, truth.head.yaw_rad)}
    joints = {}
    if truth.skeleton is not None:
        xy = truth.skeleton.joints_px
        with np.errstate(invalid="ignore"):
            inside = np.isfinite(xy).all(axis=2) & (xy[..., 0] >= 0) & (xy[..., 0] <= width) & (xy[..., 1] >= 0) & (xy[..., 1] <= height)
        codes = np.where(truth.skeleton.visible, VISIBLE, np.where(truth.skeleton.confidence > 0, OCCLUDED, NOT_LABELLED))
        codes = np.where(inside, codes, NOT_LABELLED)
        for track_id, points, row_codes in zip(truth.skeleton.track_ids, xy, codes):
            joints[int(track_id)] = tuple((float(x), float(y), int(c)) if c else (0.0, 0.0, NOT_LABELLED)
                                          for (x, y), c in zip(points, row_codes))
    rows = []
    for track_id, box, ignore in zip(truth.tracks.ids, truth.tracks.boxes, truth.ignore):
        rows.append(normalise(Annotation(
            frame=int(frame), track_id=int(track_id), box=tuple(float(v) for v in box),
            head_yaw_deg=yaws.get(int(track_id)), joints=joints.get(int(track_id)), ignore=bool(ignore),
            keyframe=keyframe, source=source,
        )))
    return rows
