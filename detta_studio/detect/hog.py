"""``hog``: OpenCV's Dalal–Triggs HOG + linear SVM people detector (the default 64×128 people model), multi-scale,
with optional ground-plane gating.

The paper uses groundHOG (a GPU HOG that searches only scales consistent with the ground plane); here OpenCV's CPU
HOG searches every scale and the ground plane then rejects boxes whose size disagrees with their position: a box is
kept when a person standing at its foot point and reaching its top edge would be between ``min_height_m`` and
``max_height_m`` tall (:func:`detta_studio.geometry.standing_heights_m`). Gating needs the frame's intrinsics and
ground plane; without them every box is kept.

The 64×128 detection window holds a person about 96 px tall with margins, so the reported box is the window
shrunk to the person (:data:`PERSON_IN_WINDOW`). Scores are the SVM margin m mapped to (0, 1) by
``1 / (1 + exp(−2 m))``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from detta_studio.geometry import standing_heights_m
from detta_studio.types import Detections, Frame

PERSON_IN_WINDOW = (0.18, 0.09, 0.64, 0.82)
"""Where the person sits in a HOG detection window: left, top, width, height as fractions of the window."""


@dataclass(frozen=True)
class HogConfig:
    """Parameters of the ``hog`` detector."""

    win_stride_px: int = 8
    """Step of the sliding window, px (8 or 4; 4 finds more, at about twice the time)."""
    scale_step: float = 1.05
    """Ratio between consecutive pyramid scales."""
    upscale: float = 1.0
    """Resize the image by this factor before detecting (> 1 finds people smaller than 96 px, slower)."""
    min_score: float = 0.5
    """Boxes below this score (0.5 = SVM margin 0) are dropped."""
    nms_iou: float = 0.5
    """Overlapping boxes above this IoU are merged by NMS (replaces OpenCV's mean-shift grouping)."""
    ground_gating: bool = True
    """Reject boxes whose height disagrees with a standing person, when the frame's geometry is known."""
    min_height_m: float = 1.4
    max_height_m: float = 2.1


class HogDetector:
    """The ``hog`` detector (see the module docstring)."""

    def __init__(self, config: HogConfig | None = None) -> None:
        self.config = config or HogConfig()
        self._hog = cv2.HOGDescriptor()
        self._hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())

    def detect(self, frame: Frame) -> Detections:
        from detta_studio.detect import non_maximum_suppression

        cfg = self.config
        image = frame.rgb
        if image.size == 0:
            return Detections(np.zeros((0, 4)), np.zeros(0), "hog")
        if cfg.upscale != 1.0:
            image = cv2.resize(image, None, fx=cfg.upscale, fy=cfg.upscale, interpolation=cv2.INTER_LINEAR)
        window_width, window_height = self._hog.winSize
        if image.shape[0] < window_height or image.shape[1] < window_width:
            return Detections(np.zeros((0, 4)), np.zeros(0), "hog")  # OpenCV crashes on images smaller than a window
        gray = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
        stride = (cfg.win_stride_px, cfg.win_stride_px)
        windows, margins = self._hog.detectMultiScale(gray, winStride=stride, padding=(8, 8), scale=cfg.scale_step,
                                                      useMeanshiftGrouping=False, groupThreshold=0)
        windows = np.asarray(windows, dtype=np.float64).reshape(-1, 4) / cfg.upscale
        scores = 1.0 / (1.0 + np.exp(-2.0 * np.asarray(margins, dtype=np.float64).reshape(-1)))
        left, top, width, height = PERSON_IN_WINDOW
        boxes = np.stack([windows[:, 0] + left * windows[:, 2], windows[:, 1] + top * windows[:, 3],
                          width * windows[:, 2], height * windows[:, 3]], axis=1)
        keep = scores >= cfg.min_score
        if cfg.ground_gating and frame.intrinsics is not None and frame.ground_plane is not None and len(boxes):
            heights = standing_heights_m(boxes, frame.intrinsics, frame.ground_plane)
            keep &= (heights >= cfg.min_height_m) & (heights <= cfg.max_height_m)
        boxes, scores = boxes[keep], scores[keep]
        kept = non_maximum_suppression(boxes, scores, cfg.nms_iou)
        return Detections(boxes[kept], scores[kept], "hog")
