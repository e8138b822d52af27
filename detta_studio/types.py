"""Records that cross stage boundaries.

Every stage of the pipeline takes and returns these frozen dataclasses; they hold numpy arrays, never framework
types. One record holds all N people of one frame (rows are people), so stages work on arrays, not per-person loops.

Coordinate frames and units (used everywhere in the project):

* **Image**: pixels, origin at the top-left corner of the top-left pixel, x right, y down. Boxes are
  ``(x, y, w, h)``: top-left corner, width, height, in pixels.
* **Camera**: metres, x right, y down, z forward along the optical axis (OpenCV convention).
* **Ground plane**: metres, origin on the ground straight below the camera, x right (as the camera's x),
  y forward (away from the camera, horizontal), z up. Ground-plane positions are ``(x, y)`` in this frame.
* **Head yaw** (the one convention of the project): the angle, about the vertical axis, between the direction the
  head faces and the line of sight from the camera to the person, in radians in (-pi, pi].
  ``0`` = the person looks straight at the camera; ``+pi/2`` = the person looks towards the image's right (+x);
  ``-pi/2`` = towards the image's left; ``pi`` = the person faces away from the camera.
  Degrees appear only at the edges (UI, tables, annotation files).
* **Time**: integer nanoseconds (``timestamp_ns``) from the recording; durations in seconds as floats.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

JOINT_NAMES: tuple[str, ...] = (
    "head",
    "neck",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
)
"""The 8 upper-body joints, in the order every (…, 8, …) array uses. Left/right are the person's own sides."""

SKELETON_EDGES: tuple[tuple[int, int], ...] = ((0, 1), (1, 2), (1, 3), (2, 4), (3, 5), (4, 6), (5, 7))
"""Bones as pairs of indices into JOINT_NAMES (head-neck, neck-shoulders, upper arms, forearms)."""

JOINT_GROUPS: dict[str, tuple[int, ...]] = {
    "head_neck": (0, 1),
    "shoulders": (2, 3),
    "elbows": (4, 5),
    "wrists": (6, 7),
}
"""Joint groups of the paper's Table III (PCKh per group)."""


class TrackState(enum.IntEnum):
    """Life-cycle state of a track."""

    TENTATIVE = 0  # seen, not yet confirmed
    CONFIRMED = 1  # confirmed and matched in this frame
    LOST = 2  # confirmed, not matched in this frame: the box is the motion model's prediction


def index_of(ids: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """Row of each id of ``wanted`` (M,) in the unique ``ids`` (N,), -1 where absent: (M,) int64."""
    ids = np.asarray(ids, dtype=np.int64)
    wanted = np.asarray(wanted, dtype=np.int64)
    if len(ids) == 0:
        return np.full(len(wanted), -1, np.int64)
    order = np.argsort(ids, kind="stable")
    position = np.clip(np.searchsorted(ids[order], wanted), 0, len(ids) - 1)
    rows = order[position]
    return np.where(ids[rows] == wanted, rows, -1).astype(np.int64)


def _array(value, dtype, shape_tail: tuple[int, ...], name: str) -> np.ndarray:
    """Converts ``value`` to a read-only array of ``dtype`` whose shape is (N, *shape_tail)."""
    array = np.array(value, dtype=dtype, copy=True)
    if array.size == 0:
        array = array.reshape((0, *shape_tail))
    if array.ndim != 1 + len(shape_tail) or array.shape[1:] != shape_tail:
        raise ValueError(f"{name}: expected shape (N, {', '.join(map(str, shape_tail))}), got {array.shape}")
    array.flags.writeable = False
    return array


def _check_rows(record: object, names: tuple[str, ...]) -> None:
    rows = {name: len(getattr(record, name)) for name in names if getattr(record, name) is not None}
    if len(set(rows.values())) > 1:
        raise ValueError(f"{type(record).__name__}: row counts differ: {rows}")


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera intrinsics, in pixels.

    ``distortion`` holds plumb-bob coefficients (k1, k2, p1, p2, k3) or is None for an undistorted image.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    distortion: tuple[float, ...] | None = None

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class GroundPlane:
    """Where the ground is, seen from the camera.

    ``camera_height_m``: height of the optical centre above the ground, metres.
    ``pitch_rad``: downward tilt of the optical axis below the horizontal, radians (positive = looking down).
    The camera has no roll. A camera point X_c maps to the ground frame (see module docstring) by
    ``x = X_c.x``, ``y = cos(p)·X_c.z − sin(p)·X_c.y``, ``z = h − (sin(p)·X_c.z + cos(p)·X_c.y)``.
    """

    camera_height_m: float
    pitch_rad: float

    def camera_to_ground(self, points_cam: np.ndarray) -> np.ndarray:
        """Maps (N, 3) camera-frame points (m) to (N, 3) ground-frame points (m)."""
        p = np.asarray(points_cam, dtype=np.float64)
        s, c = np.sin(self.pitch_rad), np.cos(self.pitch_rad)
        x = p[:, 0]
        y = c * p[:, 2] - s * p[:, 1]
        z = self.camera_height_m - (s * p[:, 2] + c * p[:, 1])
        return np.stack([x, y, z], axis=1)

    def ground_to_camera(self, points_ground: np.ndarray) -> np.ndarray:
        """Maps (N, 3) ground-frame points (m) to (N, 3) camera-frame points (m); inverse of camera_to_ground."""
        g = np.asarray(points_ground, dtype=np.float64)
        s, c = np.sin(self.pitch_rad), np.cos(self.pitch_rad)
        below = self.camera_height_m - g[:, 2]  # how far below the camera, m
        x = g[:, 0]
        y = c * below - s * g[:, 1]
        z = s * below + c * g[:, 1]
        return np.stack([x, y, z], axis=1)


@dataclass(frozen=True)
class Frame:
    """One camera frame.

    ``timestamp_ns``: capture time from the recording, ns. ``index``: 0-based position in the recording.
    ``rgb``: (H, W, 3) uint8, RGB order. ``depth``: (H, W) float32 metres, 0 or NaN where unknown, registered to
    ``rgb``. ``intrinsics`` / ``ground_plane``: known camera geometry, else None.
    """

    timestamp_ns: int
    index: int
    rgb: np.ndarray
    depth: np.ndarray | None = None
    intrinsics: Intrinsics | None = None
    ground_plane: GroundPlane | None = None

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])


@dataclass(frozen=True)
class Detections:
    """N person detections in one frame.

    ``boxes``: (N, 4) float64 ``x, y, w, h`` pixels. ``scores``: (N,) float64, higher = more confident (the
    detector's own scale). ``source``: the detector's name (``hog``, ``depth``, ``replay``, ``fused``…).
    """

    boxes: np.ndarray
    scores: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "boxes", _array(self.boxes, np.float64, (4,), "Detections.boxes"))
        object.__setattr__(self, "scores", _array(self.scores, np.float64, (), "Detections.scores"))
        _check_rows(self, ("boxes", "scores"))

    def __len__(self) -> int:
        return len(self.boxes)

    @classmethod
    def empty(cls, source: str = "") -> Detections:
        return cls(np.zeros((0, 4)), np.zeros(0), source)


@dataclass(frozen=True)
class Tracks:
    """The tracker's output for one frame: N tracks with stable ids.

    ``ids``: (N,) int64, unique within a tracker instance for its lifetime. ``boxes``: (N, 4) float64 ``x, y, w, h``
    pixels. ``ground_xy``: (N, 2) metres in the ground frame, or None when geometry is unknown.
    ``ground_velocity``: (N, 2) m/s, or None. ``age``: (N,) int64 frames since the track was created.
    ``state``: (N,) int8 of :class:`TrackState`.
    """

    ids: np.ndarray
    boxes: np.ndarray
    age: np.ndarray
    state: np.ndarray
    ground_xy: np.ndarray | None = None
    ground_velocity: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "ids", _array(self.ids, np.int64, (), "Tracks.ids"))
        object.__setattr__(self, "boxes", _array(self.boxes, np.float64, (4,), "Tracks.boxes"))
        object.__setattr__(self, "age", _array(self.age, np.int64, (), "Tracks.age"))
        object.__setattr__(self, "state", _array(self.state, np.int8, (), "Tracks.state"))
        for name in ("ground_xy", "ground_velocity"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _array(getattr(self, name), np.float64, (2,), f"Tracks.{name}"))
        _check_rows(self, ("ids", "boxes", "age", "state", "ground_xy", "ground_velocity"))

    def __len__(self) -> int:
        return len(self.ids)

    @classmethod
    def empty(cls) -> Tracks:
        return cls(np.zeros(0, np.int64), np.zeros((0, 4)), np.zeros(0, np.int64), np.zeros(0, np.int8))

    def take(self, rows: np.ndarray) -> Tracks:
        """The tracks at ``rows``: an (N,) bool mask or indices, in that order."""
        return Tracks(self.ids[rows], self.boxes[rows], self.age[rows], self.state[rows],
                      None if self.ground_xy is None else self.ground_xy[rows],
                      None if self.ground_velocity is None else self.ground_velocity[rows])


@dataclass(frozen=True)
class HeadOrientation:
    """Head orientations of N tracks in one frame.

    ``track_ids``: (N,) int64. ``yaw_rad``: (N,) float64, the project's head-yaw convention (module docstring).
    ``confidence``: (N,) float64 >= 0 (BiternionNet: the von Mises concentration kappa; 1 where a source has none).
    ``predicted``: (N,) bool, True where the value is a filter prediction without an observation in this frame.
    """

    track_ids: np.ndarray
    yaw_rad: np.ndarray
    confidence: np.ndarray
    predicted: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        object.__setattr__(self, "track_ids", _array(self.track_ids, np.int64, (), "HeadOrientation.track_ids"))
        object.__setattr__(self, "yaw_rad", _array(self.yaw_rad, np.float64, (), "HeadOrientation.yaw_rad"))
        object.__setattr__(self, "confidence", _array(self.confidence, np.float64, (), "HeadOrientation.confidence"))
        predicted = np.zeros(len(self.track_ids), bool) if self.predicted is None else self.predicted
        object.__setattr__(self, "predicted", _array(predicted, bool, (), "HeadOrientation.predicted"))
        _check_rows(self, ("track_ids", "yaw_rad", "confidence", "predicted"))

    def __len__(self) -> int:
        return len(self.track_ids)

    @classmethod
    def empty(cls) -> HeadOrientation:
        return cls(np.zeros(0, np.int64), np.zeros(0), np.zeros(0))

    def take(self, rows: np.ndarray) -> HeadOrientation:
        """The rows ``rows``: an (N,) bool mask or indices, in that order."""
        return HeadOrientation(self.track_ids[rows], self.yaw_rad[rows], self.confidence[rows], self.predicted[rows])


@dataclass(frozen=True)
class Skeleton:
    """8-joint upper-body skeletons of N tracks in one frame (joint order: :data:`JOINT_NAMES`).

    ``track_ids``: (N,) int64. ``joints_px``: (N, 8, 2) float64 image pixels (x, y).
    ``confidence``: (N, 8) float64 in [0, 1]. ``visible``: (N, 8) bool, False for occluded or undetected joints.
    ``predicted``: (N,) bool, True where the values are filter predictions without an observation in this frame.
    """

    track_ids: np.ndarray
    joints_px: np.ndarray
    confidence: np.ndarray
    visible: np.ndarray
    predicted: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        n_joints = len(JOINT_NAMES)
        object.__setattr__(self, "track_ids", _array(self.track_ids, np.int64, (), "Skeleton.track_ids"))
        object.__setattr__(self, "joints_px", _array(self.joints_px, np.float64, (n_joints, 2), "Skeleton.joints_px"))
        object.__setattr__(self, "confidence", _array(self.confidence, np.float64, (n_joints,), "Skeleton.confidence"))
        object.__setattr__(self, "visible", _array(self.visible, bool, (n_joints,), "Skeleton.visible"))
        predicted = np.zeros(len(self.track_ids), bool) if self.predicted is None else self.predicted
        object.__setattr__(self, "predicted", _array(predicted, bool, (), "Skeleton.predicted"))
        _check_rows(self, ("track_ids", "joints_px", "confidence", "visible", "predicted"))

    def __len__(self) -> int:
        return len(self.track_ids)

    @classmethod
    def empty(cls) -> Skeleton:
        n = len(JOINT_NAMES)
        return cls(np.zeros(0, np.int64), np.zeros((0, n, 2)), np.zeros((0, n)), np.zeros((0, n), bool))

    def take(self, rows: np.ndarray) -> Skeleton:
        """The rows ``rows``: an (N,) bool mask or indices, in that order."""
        return Skeleton(self.track_ids[rows], self.joints_px[rows], self.confidence[rows], self.visible[rows], self.predicted[rows])


@dataclass(frozen=True)
class GroundTruth:
    """Ground truth of one frame: person boxes with ids, and, where annotated, head yaw and joints.

    ``tracks``: boxes and ids (``state`` CONFIRMED, ``age`` 0 when unknown); ``visibility``: (N,) float64 in [0, 1],
    the visible share of each person (1 where unknown); ``ignore``: (N,) bool, boxes not to be scored
    (MOTChallenge ``conf == 0``). ``head``: yaw for the annotated subset of ids, or None.
    ``skeleton``: joints for the annotated subset, or None. ``head_size_px``: (M,) float64 per skeleton row, the
    head segment length used by PCKh (pixels), or None.
    """

    tracks: Tracks
    visibility: np.ndarray
    ignore: np.ndarray
    head: HeadOrientation | None = None
    skeleton: Skeleton | None = None
    head_size_px: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "visibility", _array(self.visibility, np.float64, (), "GroundTruth.visibility"))
        object.__setattr__(self, "ignore", _array(self.ignore, bool, (), "GroundTruth.ignore"))
        if self.head_size_px is not None:
            object.__setattr__(self, "head_size_px", _array(self.head_size_px, np.float64, (), "head_size_px"))
        if len(self.visibility) != len(self.tracks) or len(self.ignore) != len(self.tracks):
            raise ValueError("GroundTruth: visibility and ignore need one row per track")
        if self.skeleton is not None and self.head_size_px is not None and len(self.head_size_px) != len(self.skeleton):
            raise ValueError("GroundTruth: head_size_px needs one row per skeleton")


@dataclass(frozen=True)
class FrameResult:
    """Everything the pipeline knows after one frame; what sinks (MCAP writer, Rerun, viser, metrics) consume.

    ``head_raw`` / ``skeleton_raw``: the analysis modules' observations in this frame (only the tracks scheduled
    for analysis, possibly none). ``head`` / ``skeleton``: the filtered estimate for every track that has one, with
    ``predicted`` set where no observation arrived in this frame (free-flight). Each is None when the module is off.
    ``ground_truth``: from the recording, or None. ``timings_s``: seconds spent per stage on this frame.
    """

    frame: Frame
    detections: Detections
    tracks: Tracks
    head_raw: HeadOrientation | None = None
    head: HeadOrientation | None = None
    skeleton_raw: Skeleton | None = None
    skeleton: Skeleton | None = None
    ground_truth: GroundTruth | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
