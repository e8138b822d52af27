"""A sink that logs the pipeline's :class:`FrameResult` s to Rerun: an ``.rrd`` file, a live viewer, or both.

Every frame is logged on two timelines, ``frame`` (the 0-based frame index) and ``time`` (the recording's
timestamp), under these entities (``<id>`` is the track id):

==========================================================  ===========================================================
``camera/image``                                            the colour image (JPEG)
``camera/image/detections``                                 detector boxes, grey
``camera/image/tracks``                                     track boxes, one colour per id (:func:`track_color`), id labels
``camera/image/head/raw``, ``.../head/filtered``            head arrows as :func:`geometry.head_arrow_vector` draws them:
                                                            raw blue, filtered purple (faded where only predicted)
``camera/image/skeleton/raw/track_<id>``, ``.../filtered/…``  joints as keypoints of the :data:`SKELETON_CLASSES`
                                                            annotation context (joint names, :data:`SKELETON_EDGES`)
``camera/image/gt/boxes``, ``gt/head``, ``gt/skeleton/…``   ground truth, green; ``gt/labels``: "gt <id>" at the box's
                                                            top-left corner (Rerun writes box labels, the track ids, below
                                                            the box: the two never overlap)
``camera/depth``                                            depth in metres (only with ``RerunConfig.depth``)
``curves/yaw_deg/track_<id>/raw|filtered|gt``               head yaw, degrees (a sample that jumps across the ±180°
                                                            seam is logged as NaN: a gap, not a vertical line)
``curves/yaw_error_deg/track_<id>/raw|filtered``            |yaw − ground truth|, degrees
``curves/joints_px/track_<id>/raw|filtered|gt``             x and y of the 8 joints, pixels (16 series)
``curves/joint_error_px/track_<id>/raw|filtered``           distance to the ground-truth joint, pixels (8 series)
==========================================================  ===========================================================

Ground truth is assigned to tracks frame by frame by IoU matching of the boxes
(:func:`metrics.match_by_iou`). Rows are buffered and sent with ``send_columns`` every
``flush_every`` frames: one call per entity for many frames, instead of one ``log`` call per entity per frame.
A blueprint lays out the camera view beside the curves: at first all tracks' curves in one view per quantity
(legend hidden), and once the sink closes one tab per track (the :data:`TRACK_TABS` longest) with its own curves.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from detta_studio.metrics import angular_error_rad, match_by_iou
from detta_studio.files import CompleteOrDiscard, replace_atomically, temporary_beside
from detta_studio.geometry import head_arrow_vector
from detta_studio.recording.annotations import (
    FILTERED_COLOR,
    GROUND_TRUTH_COLOR,
    RAW_COLOR,
    head_anchor_arrays,
    track_color,
)
from detta_studio.types import JOINT_NAMES, SKELETON_EDGES, FrameResult, GroundTruth, HeadOrientation, Skeleton, Tracks, index_of

APPLICATION_ID = "detta"
CAMERA = "camera/image"
DEPTH = "camera/depth"
CURVES = "curves"
DETECTION_COLOR = (0.6, 0.6, 0.6)
PREDICTED_ALPHA = 0.45
"""Opacity of a filtered head arrow that is a prediction only (free-flight: no observation in this frame)."""

RAW_CLASS, FILTERED_CLASS, GROUND_TRUTH_CLASS = 1, 2, 3
SKELETON_CLASSES = {RAW_CLASS: ("raw", RAW_COLOR), FILTERED_CLASS: ("filtered", FILTERED_COLOR),
                    GROUND_TRUTH_CLASS: ("ground truth", GROUND_TRUTH_COLOR)}
"""Class id → (label, colour) of the three kinds of skeleton; each class names the joints and connects them."""

STATIC_STYLES = (
    (f"{CAMERA}/detections", rr.Boxes2D, {"radii": [0.75], "draw_order": 10.0}),
    (f"{CAMERA}/gt/boxes", rr.Boxes2D, {"radii": [1.0], "draw_order": 20.0}),
    (f"{CAMERA}/tracks", rr.Boxes2D, {"radii": [1.5], "draw_order": 30.0}),
    (f"{CAMERA}/gt/labels", rr.Points2D, {"radii": [0.5], "draw_order": 21.0}),
    (f"{CAMERA}/gt/head", rr.Arrows2D, {"radii": [1.2], "draw_order": 40.0}),
    (f"{CAMERA}/head/raw", rr.Arrows2D, {"radii": [1.2], "draw_order": 41.0}),
    (f"{CAMERA}/head/filtered", rr.Arrows2D, {"radii": [1.5], "draw_order": 42.0}),
)
"""Line widths (px) and stacking of the overlays: track boxes over ground truth over detections, arrows on top."""

TRACK_TABS = 12
"""Tracks that get their own tab of curves in the final blueprint (the longest ones)."""
WRAP_JUMP_DEG = 180.0
"""A yaw step larger than this between neighbouring samples of a track crosses the ±180° seam."""

JOINT_SERIES = tuple(f"{joint} {axis}" for joint in JOINT_NAMES for axis in ("x", "y"))
"""Names of the 16 joint-coordinate series, in the column order of ``joints_px.reshape(N, 16)``."""


@dataclass(frozen=True)
class RerunConfig:
    """What the Rerun sink logs. ``jpeg_quality``: of the logged images (1-100). ``depth``: log depth images too
    (large). ``curves``: log the per-track time series. ``flush_every``: frames buffered before they are sent
    (fewer, larger sends are faster: each entity costs a call per send; a live viewer wants a small value for
    latency), and at most ``max_buffered_mb`` of images; ``flush_interval_s``: also send once this many seconds (wall
    clock) have passed since the last send (None = no time limit; a live viewer's lag). ``min_iou``: box overlap for assigning ground truth to a
    track."""

    jpeg_quality: int = 85
    depth: bool = False
    curves: bool = True
    flush_every: int = 300
    max_buffered_mb: float = 64.0
    flush_interval_s: float | None = None
    min_iou: float = 0.5


def _rgba(rgb: tuple[float, float, float], alpha: float = 1.0) -> np.ndarray:
    return np.array([*(round(255 * c) for c in rgb), round(255 * alpha)], np.uint8)


@lru_cache(maxsize=4096)
def _track_rgba(track_id: int) -> tuple[int, int, int, int]:
    return tuple(int(v) for v in _rgba(track_color(track_id)))


def track_colors(ids: np.ndarray) -> np.ndarray:
    """(N, 4) uint8 RGBA of :func:`track_color` for each id."""
    return np.array([_track_rgba(int(i)) for i in ids], np.uint8).reshape(-1, 4)


def annotation_context() -> rr.AnnotationContext:
    """The skeleton classes: each names the 8 joints (keypoint ids = indices into JOINT_NAMES) and connects them
    by SKELETON_EDGES."""
    joints = [rr.AnnotationInfo(id=i, label=name) for i, name in enumerate(JOINT_NAMES)]
    return rr.AnnotationContext([
        rr.ClassDescription(info=rr.AnnotationInfo(id=class_id, label=label, color=_rgba(color)),
                            keypoint_annotations=joints, keypoint_connections=list(SKELETON_EDGES))
        for class_id, (label, color) in SKELETON_CLASSES.items()
    ])


def _curve_views(track: int | None) -> rrb.Vertical:
    """Yaw, yaw error and joint error views of one track (its legend: raw / filtered / gt), or of every track
    (``None``: no legend, which would cover the data of many tracks)."""
    suffix = "" if track is None else f"/track_{track}"
    title = "all tracks" if track is None else f"track {track}"
    legend = rrb.PlotLegend(visible=track is not None, corner=rrb.Corner2D.RightTop)
    return rrb.Vertical(
        rrb.TimeSeriesView(origin=f"{CURVES}/yaw_deg{suffix}", name=f"{title}: head yaw (deg)", plot_legend=legend),
        rrb.TimeSeriesView(origin=f"{CURVES}/yaw_error_deg{suffix}", name=f"{title}: yaw error vs ground truth (deg)",
                           plot_legend=legend),
        rrb.TimeSeriesView(origin=f"{CURVES}/joint_error_px{suffix}", name=f"{title}: joint error vs ground truth (px)",
                           plot_legend=rrb.PlotLegend(visible=False)),
        name=title,
    )


def blueprint(depth: bool = False, track_ids: tuple[int, ...] = ()) -> rrb.Blueprint:
    """The camera view (with every overlay) on the left, the curves on the right: one tab per track of
    ``track_ids`` and a tab of all tracks together (the only one without ``track_ids``)."""
    camera: rrb.Container | rrb.View = rrb.Spatial2DView(
        origin=CAMERA, name="camera: raw blue, filtered purple, ground truth green")
    if depth:
        camera = rrb.Vertical(camera, rrb.Spatial2DView(origin=DEPTH, name="depth (m)"))
    curves = rrb.Tabs(*(_curve_views(track) for track in track_ids), _curve_views(None),
                      rrb.TimeSeriesView(origin=f"{CURVES}/joints_px", name="joints (px)", plot_legend=rrb.PlotLegend(visible=False)))
    return rrb.Blueprint(rrb.Horizontal(camera, curves, column_shares=[3, 2]), rrb.TimePanel(timeline="frame"))


def _time_indexes(frames: np.ndarray, times_ns: np.ndarray) -> list[rr.TimeColumn]:
    return [rr.TimeColumn("frame", sequence=np.asarray(frames, np.int64)),
            rr.TimeColumn("time", timestamp=np.asarray(times_ns, np.int64).astype("datetime64[ns]"))]


class _FrameRows:
    """Rows of one entity that gets a batch of instances per frame (e.g. the boxes of all tracks), waiting to be
    sent with ``send_columns``. Components are arrays with one row per instance, or lists (strings, blobs)."""

    def __init__(self, archetype: type) -> None:
        self.archetype = archetype
        self._clear()

    def _clear(self) -> None:
        self.frames: list[int] = []
        self.times: list[int] = []
        self.lengths: list[int] = []
        self.components: dict[str, list] = {}

    def add(self, frame: int, time_ns: int, **components) -> None:
        self.frames.append(frame)
        self.times.append(time_ns)
        self.lengths.append(len(next(iter(components.values()))))
        for name, value in components.items():
            self.components.setdefault(name, []).append(value)

    def send(self, stream: rr.RecordingStream, entity: str) -> None:
        if not self.frames:
            return
        joined = {}
        for name, parts in self.components.items():
            if isinstance(parts[0], list):
                joined[name] = [item for part in parts for item in part]
            else:
                joined[name] = np.concatenate(parts)
        columns = self.archetype.columns(**joined).partition(self.lengths)
        stream.send_columns(entity, indexes=_time_indexes(self.frames, self.times), columns=columns)
        self._clear()


class _TrackRows:
    """Per-track rows of a fixed width, added for all tracks of a frame at once and split by track id when taken:
    (frame, time, id, values (width,)) rows become one column batch per id."""

    def __init__(self, width: int) -> None:
        self.width = width
        self.parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    def add(self, frame: int, time_ns: int, ids: np.ndarray, values: np.ndarray) -> None:
        ids = np.asarray(ids, np.int64)
        if len(ids):
            values = np.asarray(values, np.float64).reshape(len(ids), self.width)
            self.parts.append((np.full(len(ids), frame), np.full(len(ids), time_ns), ids, values))

    def take(self) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
        """Yields (id, frames (R,), times (R,), values (R, width)) per id, frames in the order added; empties."""
        if not self.parts:
            return
        frames, times, ids, values = (np.concatenate(column) for column in zip(*self.parts))
        self.parts = []
        order = np.argsort(ids, kind="stable")
        frames, times, ids, values = frames[order], times[order], ids[order], values[order]
        starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
        for start, stop in zip(starts, np.r_[starts[1:], len(ids)]):
            yield int(ids[start]), frames[start:stop], times[start:stop], values[start:stop]


class _Series:
    """A per-track time series entity family ``curves/<quantity>/track_<id>/<kind>`` of ``width`` scalars."""

    def __init__(self, quantity: str, kind: str, names: tuple[str, ...], style: str, wraps: bool = False) -> None:
        self.quantity, self.kind, self.names, self.style = quantity, kind, names, style
        self.rows = _TrackRows(len(names))
        self.styled: set[int] = set()
        self.wraps = wraps  # an angle in degrees: open the line at the ±180° seam
        self._last: dict[int, float] = {}  # per track, the last finite value sent (seams across sends)

    def entity(self, track_id: int) -> str:
        return f"{CURVES}/{self.quantity}/track_{track_id}/{self.kind}"

    def _style(self, track_id: int):
        width = len(self.names)
        names = [f"{track_id} {self.kind} {name}".strip() for name in self.names]
        if self.kind == "gt":
            return rr.SeriesLines(colors=[_rgba(GROUND_TRUTH_COLOR)] * width, names=names, widths=[1.0] * width)
        colors = [_track_rgba(track_id)] * width
        if self.style == "points":
            return rr.SeriesPoints(colors=colors, names=names, marker_sizes=[2.0] * width)
        return rr.SeriesLines(colors=colors, names=names, widths=[1.5] * width)

    def send(self, stream: rr.RecordingStream) -> None:
        for track_id, frames, times, values in self.rows.take():
            entity = self.entity(track_id)
            if track_id not in self.styled:
                stream.log(entity, self._style(track_id), static=True)
                self.styled.add(track_id)
            if self.wraps:
                values = self._open_at_seam(track_id, values)
            stream.send_columns(entity, indexes=_time_indexes(frames, times), columns=rr.Scalars.columns(scalars=values))

    def _open_at_seam(self, track_id: int, values: np.ndarray) -> np.ndarray:
        """(R, 1) degrees with NaN at each sample more than :data:`WRAP_JUMP_DEG` from the previous finite one."""
        values = values.copy()
        previous = self._last.get(track_id, np.nan)
        for row, value in enumerate(values[:, 0]):
            if not np.isfinite(value):
                continue
            if np.isfinite(previous) and abs(value - previous) > WRAP_JUMP_DEG:
                values[row, 0] = np.nan
            previous = value
        self._last[track_id] = previous
        return values


class _Skeletons:
    """Per-track skeleton entities ``<root>/track_<id>`` of one class: visible joints as keypoints. A track that
    disappears gets an empty row, so its last skeleton does not linger."""

    def __init__(self, root: str, class_id: int) -> None:
        self.root, self.class_id = root, class_id
        self.rows = _TrackRows(3 * len(JOINT_NAMES))  # x, y of 8 joints, then 8 visibility flags
        self.previous_ids = np.zeros(0, np.int64)
        self.styled: set[int] = set()

    def add(self, frame: int, time_ns: int, skeleton: Skeleton | None) -> None:
        ids = np.zeros(0, np.int64) if skeleton is None else skeleton.track_ids
        n = len(JOINT_NAMES)
        if len(ids):
            visible = skeleton.visible & np.isfinite(skeleton.joints_px).all(axis=2)
            joints = np.nan_to_num(skeleton.joints_px).reshape(len(ids), 2 * n)
            self.rows.add(frame, time_ns, ids, np.hstack([joints, visible]))
        gone = np.setdiff1d(self.previous_ids, ids)
        self.rows.add(frame, time_ns, gone, np.zeros((len(gone), 3 * n)))
        self.previous_ids = np.asarray(ids, np.int64)

    def send(self, stream: rr.RecordingStream) -> None:
        n = len(JOINT_NAMES)
        for track_id, frames, times, values in self.rows.take():
            joints = values[:, : 2 * n].reshape(-1, n, 2)
            visible = values[:, 2 * n :] > 0.5
            columns = rr.Points2D.columns(
                positions=joints[visible],
                keypoint_ids=np.nonzero(visible)[1],
                class_ids=np.full(int(visible.sum()), self.class_id),
            ).partition(visible.sum(axis=1))
            entity = f"{self.root}/track_{track_id}"
            if track_id not in self.styled:  # joint names show on hover, not as 8 labels per person
                stream.log(entity, rr.Points2D.from_fields(show_labels=False), static=True)
                self.styled.add(track_id)
            stream.send_columns(entity, indexes=_time_indexes(frames, times), columns=columns)


def _boxes(boxes: np.ndarray) -> dict[str, np.ndarray]:
    """(N, 4) ``x, y, w, h`` px → the centres and half sizes Rerun's Boxes2D takes."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    return {"centers": boxes[:, :2] + boxes[:, 2:] / 2, "half_sizes": boxes[:, 2:] / 2}


def _arrows(tracks: Tracks, anchor_skeleton: Skeleton | None, head: HeadOrientation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Head arrows of the tracks in ``head`` that are in ``tracks``: (M, 2) origins px, (M, 2) vectors px, (M,)
    rows into ``head``."""
    origins, lengths = head_anchor_arrays(tracks, anchor_skeleton)
    rows = index_of(tracks.ids, head.track_ids)
    keep = np.flatnonzero(rows >= 0)
    vectors = head_arrow_vector(head.yaw_rad[keep], lengths[rows[keep]]).reshape(-1, 2)
    return origins[rows[keep]].reshape(-1, 2), vectors, keep


def _take(values: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``values[rows]`` as floats, NaN where ``rows`` is -1 (also when ``values`` is empty)."""
    taken = np.full(len(rows), np.nan)
    found = rows >= 0
    taken[found] = values[rows[found]]
    return taken


def _matched_truth(tracks: Tracks, truth: GroundTruth | None, min_iou: float) -> tuple[np.ndarray, np.ndarray]:
    """Track ids and the ground-truth ids assigned to them by box IoU in this frame (equal-length int arrays)."""
    if truth is None or len(tracks) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    counted = ~truth.ignore
    track_rows, truth_rows = match_by_iou(tracks.boxes, truth.tracks.boxes[counted], min_iou)
    return tracks.ids[track_rows], truth.tracks.ids[counted][truth_rows]


class RerunSink(CompleteOrDiscard):
    """Logs :class:`FrameResult` s to a ``rerun.RecordingStream``; call :meth:`write` once per frame in order,
    then :meth:`close` (or use as a context manager). Open one with :meth:`open` (file and/or live viewer)."""

    def __init__(self, stream: rr.RecordingStream, config: RerunConfig = RerunConfig()) -> None:
        self.config = config
        self._stream = stream
        self._file: Path | None = None
        self._temporary: Path | None = None
        self._closed = False
        self._pending = 0
        self._pending_bytes = 0
        self._last_flush_s = time.monotonic()
        stream.log("/", annotation_context(), static=True)
        for entity, archetype, style in STATIC_STYLES:
            stream.log(entity, archetype.from_fields(**style), static=True)
        stream.send_blueprint(blueprint(config.depth))
        self._frame_rows: dict[str, _FrameRows] = {
            CAMERA: _FrameRows(rr.EncodedImage),
            f"{CAMERA}/detections": _FrameRows(rr.Boxes2D),
            f"{CAMERA}/tracks": _FrameRows(rr.Boxes2D),
            f"{CAMERA}/head/raw": _FrameRows(rr.Arrows2D),
            f"{CAMERA}/head/filtered": _FrameRows(rr.Arrows2D),
            f"{CAMERA}/gt/boxes": _FrameRows(rr.Boxes2D),
            f"{CAMERA}/gt/labels": _FrameRows(rr.Points2D),
            f"{CAMERA}/gt/head": _FrameRows(rr.Arrows2D),
        }
        self._track_frames: dict[int, int] = {}  # frames per track id, for the final blueprint's tabs
        self._skeletons = {
            "raw": _Skeletons(f"{CAMERA}/skeleton/raw", RAW_CLASS),
            "filtered": _Skeletons(f"{CAMERA}/skeleton/filtered", FILTERED_CLASS),
            "gt": _Skeletons(f"{CAMERA}/gt/skeleton", GROUND_TRUTH_CLASS),
        }
        self._series: dict[tuple[str, str], _Series] = {}
        for quantity, names in (("yaw_deg", ("",)), ("joints_px", JOINT_SERIES)):
            for kind in ("raw", "filtered", "gt"):
                self._series[quantity, kind] = _Series(quantity, kind, names, "points" if kind == "raw" else "lines",
                                                       wraps=quantity == "yaw_deg")
        for quantity, names in (("yaw_error_deg", ("",)), ("joint_error_px", JOINT_NAMES)):
            for kind in ("raw", "filtered"):
                self._series[quantity, kind] = _Series(quantity, kind, names, "points" if kind == "raw" else "lines")

    @classmethod
    def open(cls, rrd_path: str | os.PathLike | None = None, viewer_url: str | None = None,
             config: RerunConfig = RerunConfig(), recording_name: str | None = None) -> RerunSink:
        """A sink writing ``rrd_path`` (atomically: the file appears on :meth:`close`) and/or streaming to the
        Rerun gRPC server at ``viewer_url`` (``rerun+http://127.0.0.1:PORT/proxy``)."""
        if rrd_path is None and viewer_url is None:
            raise ValueError("RerunSink.open needs an rrd_path, a viewer_url or both")
        stream = rr.RecordingStream(APPLICATION_ID)
        stream.set_log_time_enabled(False)  # only the recording's own timelines: frame and time
        stream.set_log_tick_enabled(False)
        sinks = []
        temporary = None
        if rrd_path is not None:
            temporary = temporary_beside(rrd_path)
            sinks.append(rr.FileSink(str(temporary)))
        if viewer_url is not None:
            sinks.append(rr.GrpcSink(viewer_url))
        stream.set_sinks(*sinks)
        if recording_name:
            stream.send_recording_name(recording_name)
        sink = cls(stream, config)
        sink._file, sink._temporary = (Path(rrd_path), temporary) if rrd_path is not None else (None, None)
        return sink

    # -- one frame ----------------------------------------------------------------------------------------------
    def write(self, result: FrameResult) -> None:
        """Buffers one frame's image, overlays and curve points; sends the buffers every ``flush_every`` frames (or
        after ``flush_interval_s``)."""
        frame, t = result.frame.index, result.frame.timestamp_ns
        rows = self._frame_rows
        self._log_image(result)
        detections = result.detections
        rows[f"{CAMERA}/detections"].add(frame, t, **_boxes(detections.boxes),
                                         colors=np.tile(_rgba(DETECTION_COLOR, 0.8), (len(detections), 1)))
        tracks = result.tracks
        rows[f"{CAMERA}/tracks"].add(frame, t, **_boxes(tracks.boxes), colors=track_colors(tracks.ids),
                                     labels=[str(i) for i in tracks.ids])
        for track_id in tracks.ids.tolist():
            self._track_frames[track_id] = self._track_frames.get(track_id, 0) + 1
        self._log_heads(frame, t, result)
        self._skeletons["raw"].add(frame, t, result.skeleton_raw)
        self._skeletons["filtered"].add(frame, t, result.skeleton)
        self._log_ground_truth(frame, t, result.ground_truth)
        if self.config.curves:
            self._log_curves(frame, t, result)
        self._pending += 1
        interval = self.config.flush_interval_s
        if (self._pending >= self.config.flush_every or self._pending_bytes >= 1e6 * self.config.max_buffered_mb
                or (interval is not None and time.monotonic() - self._last_flush_s >= interval)):
            self.flush()

    def _log_image(self, result: FrameResult) -> None:
        frame = result.frame
        ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, self.config.jpeg_quality])
        if not ok:
            raise ValueError(f"frame {frame.index}: JPEG encoding failed")
        self._frame_rows[CAMERA].add(frame.index, frame.timestamp_ns, blob=[jpeg.tobytes()], media_type=["image/jpeg"])
        self._pending_bytes += jpeg.nbytes
        if self.config.depth and frame.depth is not None:
            self._stream.set_time("frame", sequence=frame.index)
            self._stream.set_time("time", timestamp=np.datetime64(frame.timestamp_ns, "ns"))
            self._stream.log(DEPTH, rr.DepthImage(np.nan_to_num(frame.depth).astype(np.float32), meter=1.0))

    def _log_heads(self, frame: int, t: int, result: FrameResult) -> None:
        for kind, head, anchor_skeleton in (("raw", result.head_raw, result.skeleton_raw), ("filtered", result.head, result.skeleton)):
            if head is None:
                continue
            origins, vectors, rows = _arrows(result.tracks, anchor_skeleton, head)
            if kind == "raw":
                colors = np.tile(_rgba(RAW_COLOR), (len(rows), 1))
            else:
                colors = np.where(head.predicted[rows, None], _rgba(FILTERED_COLOR, PREDICTED_ALPHA), _rgba(FILTERED_COLOR))
            self._frame_rows[f"{CAMERA}/head/{kind}"].add(frame, t, origins=origins, vectors=vectors, colors=colors.reshape(-1, 4))

    def _log_ground_truth(self, frame: int, t: int, truth: GroundTruth | None) -> None:
        if truth is None:
            self._skeletons["gt"].add(frame, t, None)
            return
        counted = ~truth.ignore
        ids = truth.tracks.ids[counted]
        boxes = truth.tracks.boxes[counted]
        green = np.tile(_rgba(GROUND_TRUTH_COLOR), (len(ids), 1))
        self._frame_rows[f"{CAMERA}/gt/boxes"].add(frame, t, **_boxes(boxes), colors=green)
        self._frame_rows[f"{CAMERA}/gt/labels"].add(frame, t, positions=boxes[:, :2],
                                                    labels=[f"gt {i}" for i in ids], colors=green)
        if truth.head is not None:
            origins, vectors, rows = _arrows(truth.tracks, truth.skeleton, truth.head)
            self._frame_rows[f"{CAMERA}/gt/head"].add(frame, t, origins=origins, vectors=vectors,
                                                      colors=np.tile(_rgba(GROUND_TRUTH_COLOR), (len(rows), 1)))
        self._skeletons["gt"].add(frame, t, truth.skeleton)

    def _log_curves(self, frame: int, t: int, result: FrameResult) -> None:
        """Yaw and joints per track (raw, filtered, ground truth of the matched person) and their errors."""
        series = self._series
        track_ids, truth_ids = _matched_truth(result.tracks, result.ground_truth, self.config.min_iou)
        truth = result.ground_truth
        truth_yaw = np.full(len(track_ids), np.nan)
        if truth is not None and truth.head is not None:
            truth_yaw = _take(truth.head.yaw_rad, index_of(truth.head.track_ids, truth_ids))
            has = np.isfinite(truth_yaw)
            series["yaw_deg", "gt"].rows.add(frame, t, track_ids[has], np.rad2deg(truth_yaw[has]))
        truth_joints = np.full((len(track_ids), len(JOINT_NAMES), 2), np.nan)
        if truth is not None and truth.skeleton is not None and len(truth.skeleton):
            rows = index_of(truth.skeleton.track_ids, truth_ids)
            has = rows >= 0
            joints = np.where(truth.skeleton.visible[rows[has], :, None], truth.skeleton.joints_px[rows[has]], np.nan)
            truth_joints[has] = joints
            series["joints_px", "gt"].rows.add(frame, t, track_ids[has], joints.reshape(-1, 2 * len(JOINT_NAMES)))
        for kind, head in (("raw", result.head_raw), ("filtered", result.head)):
            if head is None or len(head) == 0:
                continue
            series["yaw_deg", kind].rows.add(frame, t, head.track_ids, np.rad2deg(head.yaw_rad))
            reference = _take(truth_yaw, index_of(track_ids, head.track_ids))
            has = np.isfinite(reference)
            error = np.rad2deg(angular_error_rad(head.yaw_rad[has], reference[has]))
            series["yaw_error_deg", kind].rows.add(frame, t, head.track_ids[has], error)
        for kind, skeleton in (("raw", result.skeleton_raw), ("filtered", result.skeleton)):
            if skeleton is None or len(skeleton) == 0:
                continue
            joints = np.where(skeleton.visible[:, :, None], skeleton.joints_px, np.nan)
            series["joints_px", kind].rows.add(frame, t, skeleton.track_ids, joints.reshape(-1, 2 * len(JOINT_NAMES)))
            rows = index_of(track_ids, skeleton.track_ids)
            has = rows >= 0
            if has.any():
                error = np.linalg.norm(joints[has] - truth_joints[rows[has]], axis=2)
                series["joint_error_px", kind].rows.add(frame, t, skeleton.track_ids[has], error)

    # -- sending ------------------------------------------------------------------------------------------------
    def flush(self) -> None:
        """Sends every buffered row."""
        for entity, rows in self._frame_rows.items():
            rows.send(self._stream, entity)
        for skeletons in self._skeletons.values():
            skeletons.send(self._stream)
        for series in self._series.values():
            series.send(self._stream)
        self._pending = self._pending_bytes = 0
        self._last_flush_s = time.monotonic()

    def close(self) -> None:
        """Sends what is buffered, finishes the stream and moves the ``.rrd`` file into place."""
        if self._closed:
            return
        self.flush()
        if self.config.curves and self._track_frames:
            longest = sorted(self._track_frames, key=lambda i: (-self._track_frames[i], i))[:TRACK_TABS]
            self._stream.send_blueprint(blueprint(self.config.depth, tuple(sorted(longest))))
        self._stream.flush()
        self._stream.disconnect()
        self._closed = True
        if self._temporary is not None:
            replace_atomically(self._temporary, self._file)

    def abort(self) -> None:
        """Stops without writing the ``.rrd`` file."""
        if self._closed:
            return
        self._closed = True
        self._stream.disconnect()
        if self._temporary is not None:
            self._temporary.unlink(missing_ok=True)
