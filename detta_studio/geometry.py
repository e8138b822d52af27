"""Small geometric helpers shared by stages: boxes, projection, the ground plane, head-arrow drawing.

Frames and units are those of :mod:`detta_studio.types`.
"""

from __future__ import annotations

import numpy as np

from detta_studio.types import GroundPlane, Intrinsics


def xywh_to_xyxy(boxes: np.ndarray) -> np.ndarray:
    """(N, 4) ``x, y, w, h`` → (N, 4) ``x1, y1, x2, y2`` (pixels)."""
    boxes = np.asarray(boxes, dtype=np.float64)
    return np.concatenate([boxes[:, :2], boxes[:, :2] + boxes[:, 2:4]], axis=1)


def xyxy_to_xywh(boxes: np.ndarray) -> np.ndarray:
    """(N, 4) ``x1, y1, x2, y2`` → (N, 4) ``x, y, w, h`` (pixels)."""
    boxes = np.asarray(boxes, dtype=np.float64)
    return np.concatenate([boxes[:, :2], boxes[:, 2:4] - boxes[:, :2]], axis=1)


def iou_matrix(a_xywh: np.ndarray, b_xywh: np.ndarray) -> np.ndarray:
    """Intersection over union of every pair: (N, 4) × (M, 4) boxes ``x, y, w, h`` → (N, M) in [0, 1]
    (0 where the union is empty)."""
    a = np.asarray(a_xywh, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b_xywh, dtype=np.float64).reshape(-1, 4)
    left, top, width, height = a[:, 0:1], a[:, 1:2], a[:, 2:3], a[:, 3:4]
    overlap_w = np.minimum(left + width, b[:, 0] + b[:, 2]) - np.maximum(left, b[:, 0])
    overlap_h = np.minimum(top + height, b[:, 1] + b[:, 3]) - np.maximum(top, b[:, 1])
    intersection = np.maximum(overlap_w, 0.0, out=overlap_w) * np.maximum(overlap_h, 0.0, out=overlap_h)
    union = width * height + b[:, 2] * b[:, 3] - intersection
    return intersection / np.where(union > 0, union, np.inf)


def iou_rows(a_xywh: np.ndarray, b_xywh: np.ndarray) -> np.ndarray:
    """Intersection over union of row i of ``a`` with row i of ``b``: (K, 4) and (K, 4) boxes → (K,) in [0, 1]."""
    a = np.asarray(a_xywh, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b_xywh, dtype=np.float64).reshape(-1, 4)
    overlap_w = np.minimum(a[:, 0] + a[:, 2], b[:, 0] + b[:, 2]) - np.maximum(a[:, 0], b[:, 0])
    overlap_h = np.minimum(a[:, 1] + a[:, 3], b[:, 1] + b[:, 3]) - np.maximum(a[:, 1], b[:, 1])
    intersection = np.maximum(overlap_w, 0.0) * np.maximum(overlap_h, 0.0)
    union = a[:, 2] * a[:, 3] + b[:, 2] * b[:, 3] - intersection
    return intersection / np.where(union > 0, union, np.inf)


DENSE_PAIRS = 4096
"""Up to this many box pairs, :func:`iou_pairs` computes the full matrix (cheaper than the sweep's bookkeeping)."""


def iou_pairs(a_xywh: np.ndarray, b_xywh: np.ndarray, minimum: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pairs of (N, 4) ``a`` and (M, 4) ``b`` boxes whose IoU is >= ``minimum`` (> 0), without the N × M
    matrix beyond small sizes: only boxes whose horizontal extents can overlap are compared (a sweep over ``b``
    sorted by left edge).
    Returns (rows into a, cols into b, IoU), in row-major order like ``np.nonzero(iou_matrix(a, b) >= minimum)``."""
    a = np.asarray(a_xywh, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b_xywh, dtype=np.float64).reshape(-1, 4)
    if len(a) * len(b) <= DENSE_PAIRS:
        iou = iou_matrix(a, b)
        rows, cols = np.nonzero(iou >= minimum)
        return rows.astype(np.int64), cols.astype(np.int64), iou[rows, cols]
    order = np.argsort(b[:, 0], kind="stable")
    lefts = b[order, 0]
    first = np.searchsorted(lefts, a[:, 0] - b[:, 2].max())  # a b box starting further left cannot reach a
    last = np.searchsorted(lefts, a[:, 0] + a[:, 2], side="right")
    counts = np.maximum(last - first, 0)
    rows = np.repeat(np.arange(len(a)), counts)
    offsets = np.arange(len(rows)) - np.repeat(np.cumsum(counts) - counts, counts)
    cols = order[np.repeat(first, counts) + offsets]
    iou = iou_rows(a[rows], b[cols])
    keep = iou >= minimum
    rows, cols, iou = rows[keep], cols[keep], iou[keep]
    row_major = np.lexsort((cols, rows))
    return rows[row_major], cols[row_major], iou[row_major]


def project_points(points_cam: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """(N, 3) camera-frame points (m, z > 0) → (N, 2) pixels, pinhole model without distortion."""
    p = np.asarray(points_cam, dtype=np.float64)
    z = p[:, 2]
    return np.stack([intrinsics.fx * p[:, 0] / z + intrinsics.cx, intrinsics.fy * p[:, 1] / z + intrinsics.cy], axis=1)


def pixel_rays(pixels: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """(N, 2) pixels → (N, 3) camera-frame ray directions with z = 1."""
    px = np.asarray(pixels, dtype=np.float64)
    return np.stack(
        [(px[:, 0] - intrinsics.cx) / intrinsics.fx, (px[:, 1] - intrinsics.cy) / intrinsics.fy, np.ones(len(px))], axis=1
    )


def pixels_to_ground(pixels: np.ndarray, intrinsics: Intrinsics, ground: GroundPlane) -> np.ndarray:
    """(N, 2) pixels of points on the ground (e.g. feet) → (N, 2) ground-plane ``x, y`` metres.

    Rows whose ray does not hit the ground in front of the camera are NaN.
    """
    rays = ground.camera_to_ground(pixel_rays(pixels, intrinsics)) - ground.camera_to_ground(np.zeros((1, 3)))
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = -ground.camera_height_m / rays[:, 2]  # ray origin is at height h; reach z = 0
    scale = np.where(scale > 0, scale, np.nan)
    return rays[:, :2] * scale[:, None]


def ground_to_pixels(ground_xy: np.ndarray, intrinsics: Intrinsics, ground: GroundPlane, height_m: float | np.ndarray = 0.0) -> np.ndarray:
    """(N, 2) ground-plane ``x, y`` metres at height ``height_m`` above the ground (a number, or (N,) per point)
    → (N, 2) pixels."""
    g = np.asarray(ground_xy, dtype=np.float64).reshape(-1, 2)
    points = np.column_stack([g, np.broadcast_to(np.asarray(height_m, dtype=np.float64), (len(g),))])
    return project_points(ground.ground_to_camera(points), intrinsics)


def wrap_angle(angle_rad: np.ndarray | float) -> np.ndarray:
    """Wraps angles to (-pi, pi]."""
    wrapped = np.mod(np.asarray(angle_rad, dtype=np.float64) + np.pi, 2 * np.pi) - np.pi
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def head_arrow_vector(yaw_rad: np.ndarray | float, length_px: np.ndarray | float) -> np.ndarray:
    """How every viewer of the project draws a head yaw in the image: an arrow seen from slightly above.

    Returns (..., 2) pixel offsets from the head. Looking at the camera (yaw 0) draws an arrow straight down
    (towards the viewer), looking right (+pi/2) to the right, facing away (pi) straight up, foreshortened to half
    length along the image's y axis.
    """
    yaw = np.asarray(yaw_rad, dtype=np.float64)
    length = np.asarray(length_px, dtype=np.float64)
    return np.stack([np.sin(yaw) * length, 0.5 * np.cos(yaw) * length], axis=-1)


def foot_points(boxes_xywh: np.ndarray) -> np.ndarray:
    """(N, 4) boxes ``x, y, w, h`` → (N, 2) bottom-centre pixels (where a standing person touches the ground)."""
    boxes = np.asarray(boxes_xywh, dtype=np.float64).reshape(-1, 4)
    return np.stack([boxes[:, 0] + boxes[:, 2] / 2, boxes[:, 1] + boxes[:, 3]], axis=1)


def standing_heights_m(boxes_xywh: np.ndarray, intrinsics: Intrinsics, ground: GroundPlane) -> np.ndarray:
    """(N,) height in metres of a person standing on the ground at each box's bottom centre whose head reaches the
    box's top edge (NaN where the bottom edge lies above the horizon). Pinhole model, no roll."""
    boxes = np.asarray(boxes_xywh, dtype=np.float64).reshape(-1, 4)
    forward = pixels_to_ground(foot_points(boxes), intrinsics, ground)[:, 1]  # ground y of the foot point, m
    s, c = np.sin(ground.pitch_rad), np.cos(ground.pitch_rad)
    v = (boxes[:, 1] - intrinsics.cy) / intrinsics.fy  # top edge: camera y / z of the head
    # A point at height H above (·, forward) has camera y = c·b − s·forward, z = s·b + c·forward with b = h − H;
    # the head is seen at the top edge where y − v·z = 0.
    with np.errstate(invalid="ignore", divide="ignore"):
        below_camera = forward * (s + v * c) / (c - v * s)
    return ground.camera_height_m - below_camera
