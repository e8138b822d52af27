"""Cutting the crops of all tracks of a frame in one go: regions relative to the person box, clipping to the image,
skipping with a reason, and one resampling call per crop, from the pyramid level its scale needs.

Boxes and regions are ``x, y, w, h`` pixels, origin at the top-left corner of the top-left pixel (types.py).
A crop of size (H, W) maps back to the image by ``image = origin + crop * scale`` (continuous coordinates, the
crop's own origin at its top-left corner), so keypoints found in a crop go back with :meth:`CropBatch.to_image`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

MAX_PYRAMID_LEVEL = 4


def head_square(boxes: np.ndarray) -> np.ndarray:
    """The head region of full-body person boxes: a square of side 0.22·h centred horizontally on the box, its centre
    0.075·h below the box top (a head is about 1/7.5 of a person's height; the rest is margin, since the head is
    not always above the box centre). (N, 4) → (N, 4) px."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    side = 0.22 * boxes[:, 3]
    centre_x = boxes[:, 0] + boxes[:, 2] / 2
    centre_y = boxes[:, 1] + 0.075 * boxes[:, 3]
    return np.stack([centre_x - side / 2, centre_y - side / 2, side, side], axis=1)


def head_and_shoulders(boxes: np.ndarray) -> np.ndarray:
    """The top part of full-body person boxes, as the DetTA ROS BiternionNet (v2) cut it from upper-body boxes:
    0.42·h wide (about shoulder width plus margin), 0.6 times as tall as wide, centred horizontally, from 0.01·h above
    the box top. (N, 4) → (N, 4) px."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    width = 0.42 * boxes[:, 3]
    centre_x = boxes[:, 0] + boxes[:, 2] / 2
    return np.stack([centre_x - width / 2, boxes[:, 1] - 0.01 * boxes[:, 3], width, 0.6 * width], axis=1)


def padded_square(boxes: np.ndarray, padding: float = 0.3) -> np.ndarray:
    """A square around each box, side ``(1 + padding) · max(w, h)``, centred on the box (for pose backends that want
    the whole person with some context). (N, 4) → (N, 4) px."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    side = (1.0 + padding) * np.maximum(boxes[:, 2], boxes[:, 3])
    centre = boxes[:, :2] + boxes[:, 2:] / 2
    return np.column_stack([centre - side[:, None] / 2, side, side])


def clip_boxes(boxes: np.ndarray, width: int, height: int) -> np.ndarray:
    """Intersects (N, 4) boxes with the image ``[0, width] × [0, height]``; empty intersections get w = h = 0."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    corners = np.clip(np.concatenate([boxes[:, :2], boxes[:, :2] + boxes[:, 2:]], axis=1), 0, [width, height, width, height])
    return np.concatenate([corners[:, :2], np.maximum(corners[:, 2:] - corners[:, :2], 0)], axis=1)


@dataclass(frozen=True)
class CropBatch:
    """The crops of one frame.

    ``crops``: (K, H, W, 3) uint8 RGB. ``rows``: (K,) indices of the input regions they come from.
    ``origin_px``: (K, 2) image position of each crop's top-left corner; ``scale``: (K, 2) image pixels per crop
    pixel along x and y. ``skipped``: input row → why it has no crop.
    """

    crops: np.ndarray
    rows: np.ndarray
    origin_px: np.ndarray
    scale: np.ndarray
    skipped: dict[int, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.rows)

    def to_image(self, points_crop: np.ndarray, which: np.ndarray | None = None) -> np.ndarray:
        """(K, J, 2) points in crop pixels (continuous, origin at the crop's corner) → (K, J, 2) image pixels.
        ``which``: a boolean mask or indices selecting the crops the points belong to (default: all, in order)."""
        origin = self.origin_px if which is None else self.origin_px[which]
        scale = self.scale if which is None else self.scale[which]
        return origin[:, None, :] + np.asarray(points_crop, dtype=np.float64) * scale[:, None, :]


def _pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    pyramid = [image]
    for _ in range(levels):
        if min(pyramid[-1].shape[:2]) < 2:
            break
        pyramid.append(cv2.pyrDown(pyramid[-1]))
    return pyramid


def _sample(image: np.ndarray, region: np.ndarray, level_scale: float, out: np.ndarray) -> None:
    """Bilinear resampling of one ``x, y, w, h`` region of ``image`` (a pyramid level ``level_scale`` times smaller
    than the frame) into ``out`` (H, W, 3); outside the image is black. The sampling grid is separable (columns
    depend on x only, rows on y only), so the maps are one row and one column, broadcast."""
    height, width = out.shape[:2]
    x, y, w, h = region
    # Continuous frame coordinates of the pixel centres → pixel-centre coordinates of the pyramid level.
    map_x = ((x + (np.arange(width) + 0.5) / width * w) / level_scale - 0.5).astype(np.float32)
    map_y = ((y + (np.arange(height) + 0.5) / height * h) / level_scale - 0.5).astype(np.float32)
    cv2.remap(image, np.broadcast_to(map_x, (height, width)), np.broadcast_to(map_y[:, None], (height, width)),
              cv2.INTER_LINEAR, dst=out, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def extract_crops(image: np.ndarray, regions: np.ndarray, size_hw: tuple[int, int], min_side_px: float = 8.0,
                  clip: bool = True, boxes: np.ndarray | None = None) -> CropBatch:
    """Cuts and resizes (N, 4) regions of an (H, W, 3) uint8 image to crops of ``size_hw`` = (height, width).

    ``clip=True``: each region is first intersected with the image and the intersection is resized (the crop then
    holds only image pixels); ``clip=False``: the region is kept as it is and the parts outside the image are black
    (padding). Rows are skipped, with the reason in ``skipped``, when the region is not finite, lies outside the
    image, or its part inside the image is smaller than ``min_side_px`` on a side; with ``boxes`` (N, 4) given (e.g.
    the person boxes a padded region was made from), these tests apply to them instead. Regions much larger than the
    crop are sampled from a pyramid level (no aliasing).
    """
    regions = np.asarray(regions, dtype=np.float64).reshape(-1, 4)
    tested = regions if boxes is None else np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    image_h, image_w = image.shape[:2]
    height, width = size_hw
    finite = np.isfinite(tested).all(axis=1) & (tested[:, 2:] > 0).all(axis=1)
    if tested is not regions:
        finite &= np.isfinite(regions).all(axis=1) & (regions[:, 2:] > 0).all(axis=1)
    inside = clip_boxes(np.where(finite[:, None], tested, 0.0), image_w, image_h)
    kept = finite & (inside[:, 2:] > 0).all(axis=1) & (inside[:, 2:].min(axis=1) >= min_side_px)
    skipped = {} if kept.all() else _skip_reasons(finite, inside, min_side_px)
    keep = np.flatnonzero(kept)
    used = clip_boxes(regions[keep], image_w, image_h) if clip else regions[keep]
    scale = used[:, 2:] / [width, height]
    # Pyramid level: how many halvings the crop's smaller scale allows (a scale below 2 samples the frame itself).
    levels = np.minimum(np.floor(np.log2(np.maximum(scale.min(axis=1), 1.0))), MAX_PYRAMID_LEVEL).astype(int)
    crops = np.empty((len(keep), height, width, 3), np.uint8)
    if len(keep):
        pyramid = _pyramid(np.ascontiguousarray(image), int(levels.max()))
        for region, level, crop in zip(used, np.minimum(levels, len(pyramid) - 1).tolist(), crops):
            _sample(pyramid[level], region, 2.0**level, crop)
    return CropBatch(crops, keep.astype(np.int64), used[:, :2].copy(), scale, skipped)


def _skip_reasons(finite: np.ndarray, inside: np.ndarray, min_side_px: float) -> dict[int, str]:
    """Row → why it has no crop: not ``finite`` (N,) bool, or its part ``inside`` (N, 4) the image empty or smaller
    than ``min_side_px`` on a side."""
    empty = finite & ((inside[:, 2] <= 0) | (inside[:, 3] <= 0))
    small = finite & ~empty & (np.minimum(inside[:, 2], inside[:, 3]) < min_side_px)
    skipped = {int(row): "invalid box (not finite or not positive size)" for row in np.flatnonzero(~finite)}
    skipped.update({int(row): "outside the image" for row in np.flatnonzero(empty)})
    skipped.update({int(row): f"too small ({inside[row, 2]:.0f}x{inside[row, 3]:.0f} px inside the image, minimum "
                              f"{min_side_px:g} px)" for row in np.flatnonzero(small)})
    return skipped


def black_outside(batch: CropBatch, boxes: np.ndarray, margin: float) -> np.ndarray:
    """The crops of ``batch`` with everything outside each person's box (grown by ``margin`` of its size on every
    side) set to black, so a pose backend sees only that person, not a neighbour the padded crop also holds.
    ``boxes``: (N, 4) px, the boxes of all input rows (``batch.rows`` indexes them). Returns (K, H, W, 3) uint8."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)[batch.rows]
    grown = np.column_stack([boxes[:, :2] - margin * boxes[:, 2:], boxes[:, 2:] * (1 + 2 * margin)])
    low = (grown[:, :2] - batch.origin_px) / batch.scale  # (K, 2) crop px
    high = (grown[:, :2] + grown[:, 2:] - batch.origin_px) / batch.scale
    height, width = batch.crops.shape[1:3]
    # The pixels whose centres (index + 0.5) lie in [low, high]: one run of columns and one of rows per crop.
    first = np.clip(np.ceil(low - 0.5), 0, [width, height]).astype(np.int64)  # (K, 2) first kept column, row
    end = np.clip(np.floor(high - 0.5) + 1, first, [width, height]).astype(np.int64)  # one past the last kept
    masked = batch.crops.copy()
    for crop, (first_col, first_row), (end_col, end_row) in zip(masked, first, end):
        crop[:first_row] = 0
        crop[end_row:] = 0
        crop[:, :first_col] = 0
        crop[:, end_col:] = 0
    return masked
