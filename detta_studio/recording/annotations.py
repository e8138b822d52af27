"""Drawing results as ``foxglove.ImageAnnotations``: boxes with id labels, head arrows, skeleton lines.

Foxglove draws these over the camera image natively. Rerun's own MCAP loader (0.41) does not draw
``ImageAnnotations`` (it shows them as protobuf messages only), and viser shows images: for those,
:func:`draw_annotations` rasterises the very same annotations into the image with OpenCV, so every viewer shows
one drawing. Colours per track id come from :func:`track_color`, which every viewer of the project uses.
"""

from __future__ import annotations

import colorsys

import cv2
import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from foxglove_schemas_protobuf.TextAnnotation_pb2 import TextAnnotation

from detta_studio.geometry import head_arrow_vector
from detta_studio.types import SKELETON_EDGES, GroundTruth, HeadOrientation, Skeleton, Tracks, index_of

GROUND_TRUTH_COLOR = (0.1, 0.85, 0.2)
RAW_COLOR = (0.2, 0.5, 1.0)  # analysis module output (the paper's blue)
FILTERED_COLOR = (0.7, 0.2, 0.9)  # track-smoothed value (the paper's purple)


def track_color(track_id: int) -> tuple[float, float, float]:
    """A bright, stable RGB colour in [0, 1] for a track id (golden-ratio hue steps)."""
    hue = (int(track_id) * 0.618033988749895) % 1.0
    return colorsys.hsv_to_rgb(hue, 0.75, 1.0)


def _color(rgb: tuple[float, float, float], alpha: float = 1.0) -> Color:
    return Color(r=rgb[0], g=rgb[1], b=rgb[2], a=alpha)


def _set_time(annotation, timestamp_ns: int) -> None:
    annotation.timestamp.seconds, annotation.timestamp.nanos = divmod(int(timestamp_ns), 1_000_000_000)


def _points(kind: int, xy: np.ndarray, rgb: tuple[float, float, float], thickness: float, timestamp_ns: int) -> PointsAnnotation:
    """(N, 2) pixel positions as one ``PointsAnnotation`` (through ``tolist``: Python floats, no numpy scalars)."""
    annotation = PointsAnnotation(type=kind, outline_color=_color(rgb), thickness=thickness)
    annotation.points.extend([Point2(x=x, y=y) for x, y in np.asarray(xy, np.float64).reshape(-1, 2).tolist()])
    _set_time(annotation, timestamp_ns)
    return annotation


def add_boxes(annotations: ImageAnnotations, timestamp_ns: int, ids: np.ndarray, boxes: np.ndarray,
              color: tuple[float, float, float] | None = None, label: str = "", label_below: bool = False) -> None:
    """Adds one closed rectangle and one id label per box (``x, y, w, h`` px); colour per id unless given. The
    label sits above the box's top-left corner, or below its bottom-left corner with ``label_below``."""
    for track_id, (x, y, w, h) in zip(np.asarray(ids).tolist(), np.asarray(boxes, np.float64).reshape(-1, 4).tolist()):
        rgb = color or track_color(track_id)
        corners = [[x, y], [x + w, y], [x + w, y + h], [x, y + h]]
        annotations.points.append(_points(PointsAnnotation.LINE_LOOP, corners, rgb, 2.0, timestamp_ns))
        baseline = y + h + 16 if label_below else y - 2
        text = TextAnnotation(position=Point2(x=x, y=baseline), text=f"{label}{track_id}", font_size=14,
                              text_color=_color(rgb), background_color=_color((0, 0, 0), 0.5))
        _set_time(text, timestamp_ns)
        annotations.texts.append(text)


def add_head_arrows(annotations: ImageAnnotations, timestamp_ns: int, head: HeadOrientation, origins_px: dict[int, np.ndarray],
                    lengths_px: dict[int, float], color: tuple[float, float, float]) -> None:
    """Adds one arrow per head (drawn as :func:`geometry.head_arrow_vector` says) from each track's head position."""
    segments = []
    for track_id, yaw in zip(head.track_ids, head.yaw_rad):
        if int(track_id) not in origins_px:
            continue
        start = origins_px[int(track_id)]
        end = start + head_arrow_vector(yaw, lengths_px[int(track_id)])
        back = head_arrow_vector(yaw, 0.3 * lengths_px[int(track_id)])
        side = np.array([-back[1], back[0]])
        segments += [start, end, end, end - back + 0.5 * side, end, end - back - 0.5 * side]
    if segments:
        annotations.points.append(_points(PointsAnnotation.LINE_LIST, np.array(segments), color, 2.5, timestamp_ns))


_EDGES = np.array(SKELETON_EDGES)  # (E, 2) joint indices


def add_skeletons(annotations: ImageAnnotations, timestamp_ns: int, skeleton: Skeleton, color: tuple[float, float, float]) -> None:
    """Adds the bones (between visible joints) and the visible joints of every skeleton, skeleton by skeleton and
    in :data:`SKELETON_EDGES` / joint order."""
    bones = skeleton.visible[:, _EDGES[:, 0]] & skeleton.visible[:, _EDGES[:, 1]]  # (N, E)
    segments = skeleton.joints_px[:, _EDGES][bones]  # (bones, 2 ends, 2)
    joints = skeleton.joints_px[skeleton.visible]  # (visible joints, 2)
    if len(segments):
        annotations.points.append(_points(PointsAnnotation.LINE_LIST, segments, color, 2.0, timestamp_ns))
    if len(joints):
        annotations.points.append(_points(PointsAnnotation.POINTS, joints, color, 5.0, timestamp_ns))


def head_anchor_arrays(tracks: Tracks, skeleton: Skeleton | None) -> tuple[np.ndarray, np.ndarray]:
    """Where to draw each track's head arrow and how long, for all N tracks at once: (N, 2) origins px (the
    skeleton's head joint where visible, else the box's top centre lowered by a tenth of its height) and (N,)
    lengths px (0.6 of the box width, at least 12)."""
    x, y, w, h = np.asarray(tracks.boxes, dtype=np.float64).reshape(-1, 4).T
    origins = np.stack([x + w / 2, y + 0.1 * h], axis=1)
    lengths = np.maximum(12.0, 0.6 * w)
    if skeleton is not None and len(skeleton) and len(tracks):
        rows = index_of(tracks.ids, skeleton.track_ids)
        use = (rows >= 0) & skeleton.visible[:, 0]
        origins[rows[use]] = skeleton.joints_px[use, 0]
    return origins, lengths


def head_anchors(tracks: Tracks, skeleton: Skeleton | None) -> tuple[dict[int, np.ndarray], dict[int, float]]:
    """:func:`head_anchor_arrays` keyed by track id."""
    origins, lengths = head_anchor_arrays(tracks, skeleton)
    ids = [int(i) for i in tracks.ids]
    return dict(zip(ids, origins)), dict(zip(ids, lengths.tolist()))


def result_annotations(timestamp_ns: int, tracks: Tracks, head: HeadOrientation | None, skeleton: Skeleton | None,
                       head_raw: HeadOrientation | None = None, skeleton_raw: Skeleton | None = None) -> ImageAnnotations:
    """Annotations of one frame's pipeline output: track boxes, the raw observations (blue, when given) under the
    filtered head arrows and skeletons (purple)."""
    annotations = ImageAnnotations()
    add_boxes(annotations, timestamp_ns, tracks.ids, tracks.boxes)
    for kind_head, kind_skeleton, color in ((head_raw, skeleton_raw, RAW_COLOR), (head, skeleton, FILTERED_COLOR)):
        if kind_skeleton is not None and len(kind_skeleton):
            add_skeletons(annotations, timestamp_ns, kind_skeleton, color)
        if kind_head is not None and len(kind_head):
            origins, lengths = head_anchors(tracks, kind_skeleton)
            add_head_arrows(annotations, timestamp_ns, kind_head, origins, lengths, color)
    return annotations


def ground_truth_annotations(timestamp_ns: int, truth: GroundTruth) -> ImageAnnotations:
    """Annotations of one frame's ground truth, all in green: boxes, head arrows, skeletons."""
    annotations = ImageAnnotations()
    counted = ~truth.ignore
    add_boxes(annotations, timestamp_ns, truth.tracks.ids[counted], truth.tracks.boxes[counted], GROUND_TRUTH_COLOR, "gt ",
              label_below=True)
    if truth.skeleton is not None and len(truth.skeleton):
        add_skeletons(annotations, timestamp_ns, truth.skeleton, GROUND_TRUTH_COLOR)
    if truth.head is not None and len(truth.head):
        origins, lengths = head_anchors(truth.tracks, truth.skeleton)
        add_head_arrows(annotations, timestamp_ns, truth.head, origins, lengths, GROUND_TRUTH_COLOR)
    return annotations


def _rgb255(color: Color) -> tuple[int, int, int]:
    """A foxglove colour as an RGB tuple of 0-255 (the images here are RGB, so no channel swap)."""
    return (round(255 * color.r), round(255 * color.g), round(255 * color.b))


def draw_annotations(rgb: np.ndarray, *annotations: ImageAnnotations) -> np.ndarray:
    """Rasterises ``foxglove.ImageAnnotations`` into a copy of an (H, W, 3) uint8 RGB image, as Foxglove draws
    them: points, line loops, strips and lists with their thickness (px) and outline colour, and texts (font size
    in px) on their background. Returns the new image."""
    canvas = np.ascontiguousarray(rgb).copy()
    for message in annotations:
        for points in message.points:
            xy = np.array([(p.x, p.y) for p in points.points], np.float64).reshape(-1, 2)
            if len(xy) == 0:
                continue
            color = _rgb255(points.outline_color)
            thickness = max(1, round(points.thickness))
            pixels = np.round(xy).astype(np.int32)
            if points.type == PointsAnnotation.POINTS:
                for x, y in pixels.tolist():
                    cv2.circle(canvas, (x, y), max(1, thickness // 2), color, -1, cv2.LINE_AA)
            elif points.type == PointsAnnotation.LINE_LIST:
                segments = list(pixels[: len(pixels) // 2 * 2].reshape(-1, 2, 2))
                cv2.polylines(canvas, segments, False, color, thickness, cv2.LINE_AA)
            else:
                cv2.polylines(canvas, [pixels], points.type == PointsAnnotation.LINE_LOOP, color, thickness, cv2.LINE_AA)
        for text in message.texts:
            scale = max(text.font_size, 8.0) / 30.0
            (width, height), baseline = cv2.getTextSize(text.text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
            x, y = round(text.position.x), round(text.position.y)
            if text.background_color.a > 0:
                top, bottom = max(0, y - height - 2), min(canvas.shape[0], y + baseline)
                left, right = max(0, x), min(canvas.shape[1], x + width + 2)
                if bottom > top and right > left:
                    patch = canvas[top:bottom, left:right].astype(np.float32)
                    background = np.array(_rgb255(text.background_color), np.float32)
                    alpha = text.background_color.a
                    canvas[top:bottom, left:right] = np.round(patch * (1 - alpha) + background * alpha).astype(np.uint8)
            cv2.putText(canvas, text.text, (x + 1, y - 1), cv2.FONT_HERSHEY_SIMPLEX, scale,
                        _rgb255(text.text_color), 1, cv2.LINE_AA)
    return canvas
