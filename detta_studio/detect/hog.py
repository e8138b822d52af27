"""``hog``: OpenCV's Dalal–Triggs HOG + linear SVM people detector (the default 64×128 people model), multi-scale,
searching only where a person can stand when the ground plane is known.

Without the frame's intrinsics and ground plane, OpenCV's ``detectMultiScale`` scans every pyramid level (scales
1, 1.05, 1.05², … while the 64×128 window fits) at every position. With them, as the paper's groundHOG does, only
the levels and image rows where a ``min_height_m``–``max_height_m`` person can stand are scanned
(:func:`scan_plan`): a window at pyramid scale s and top row y holds a person box (:data:`PERSON_IN_WINDOW`) whose
foot row and pixel height fix how tall a person standing there would be
(:func:`detta_studio.geometry.standing_heights_m`; with no camera roll this depends on the row alone); a level is
scanned only over the band of rows where that height lies in range — widened by ``height_tolerance``, since HOG
gives every person one box size per level (:func:`gate_heights_m`) — and a level without such rows not at all.
The ground-plane scan steps through the pyramid twice as coarsely (``ground_scale_step`` = 1.05²: every other
level). The geometry is the frame's, else the recording's Tsai calibration's (``make_detector`` passes it;
PETS09-S2L1 keeps one). Every box is then gated by the same rule (boxes whose height disagrees with their foot point
are rejected), so with ``ground_scale_step`` = ``scale_step`` the ground-plane scan keeps exactly the boxes the full
scan with gating keeps, at a fraction of the work.

The 64×128 detection window holds a person about 96 px tall with margins, so the reported box is the window
shrunk to the person (:data:`PERSON_IN_WINDOW`). Scores are the SVM margin m mapped to (0, 1) by
``1 / (1 + exp(−2 m))``.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from detta_studio.geometry import standing_heights_m
from detta_studio.types import Detections, Frame, GroundPlane, Intrinsics

PERSON_IN_WINDOW = (0.18, 0.09, 0.64, 0.82)
"""Where the person sits in a HOG detection window: left, top, width, height as fractions of the window."""
WINDOW_WH = (64, 128)
"""OpenCV's default people detector window, px."""
PADDING_PX = 8
"""Windows may reach this far past the image border (OpenCV's ``padding``; the border is reflected)."""
MAX_LEVELS = 64
"""OpenCV's ``nlevels``."""


@dataclass(frozen=True)
class ScanLevel:
    """One pyramid level of a HOG scan: image px per level px (the window covers 64·scale × 128·scale px of the
    detector's input image) and the window top rows scanned, in level px, first and last inclusive, on the grid
    ``-PADDING_PX + k · win_stride_px``."""

    scale: float
    first_row: int
    last_row: int


@dataclass(frozen=True)
class HogConfig:
    """Parameters of the ``hog`` detector."""

    win_stride_px: int = 8
    """Step of the sliding window, px (8 or 4; 4 finds more, at about twice the time)."""
    scale_step: float = 1.05
    """Ratio between consecutive pyramid scales of the full scan (OpenCV's ``detectMultiScale``)."""
    ground_scale_step: float = 1.05 ** 2
    """Ratio between consecutive pyramid scales of the ground-plane scan: every other level of the full scan's
    pyramid (chosen on ``detta bench hog``'s frames, see BENCHMARKS.md; ``scale_step`` scans every level, the boxes
    and scores of the full scan with gating)."""
    upscale: float = 1.0
    """Resize the image by this factor before detecting (> 1 finds people smaller than 96 px, slower)."""
    min_score: float = 0.5
    """Boxes below this score (0.5 = SVM margin 0) are dropped."""
    nms_iou: float = 0.5
    """Overlapping boxes above this IoU are merged by NMS (replaces OpenCV's mean-shift grouping)."""
    ground_gating: bool = True
    """Reject boxes whose height disagrees with a standing person, when the frame's geometry is known."""
    ground_scan: bool = True
    """With gating and the frame's geometry: scan only the levels and rows where such a person can stand."""
    min_height_m: float = 1.4
    max_height_m: float = 2.1
    height_tolerance: float = 1.2
    """A box passes as a ``min_height_m``–``max_height_m`` person when the height it implies lies within this factor
    of that range (:func:`gate_heights_m`). HOG reports one box size per pyramid level, the window shrunk by a fixed
    fraction (:data:`PERSON_IN_WINDOW`), whatever the size of the person it fired on, so the heights true detections
    imply spread past the range: where a person falls between two scanned levels, and upwards where people are
    smaller than the smallest level's box. Of 1.1, 1.15, 1.2, 1.25, 1.3 and √2, the smallest that keeps the full
    scan's recall on both of ``detta bench hog``'s recordings is 1.15; 1.2 adds one step of margin (chosen on those
    frames, checked on other frames of them; BENCHMARKS.md)."""


def gate_heights_m(config: HogConfig) -> tuple[float, float]:
    """The implied standing heights, m, lowest and highest, of the boxes the ground-plane gate and scan keep:
    ``[min_height_m / height_tolerance, max_height_m · height_tolerance]``."""
    return config.min_height_m / config.height_tolerance, config.max_height_m * config.height_tolerance


def pyramid_scales(image_hw: tuple[int, int], scale_step: float) -> list[float]:
    """The scales of OpenCV's detectMultiScale pyramid for an image of (height, width) px: 1, step, step², … while
    the level (rounded size) still holds the window, at most MAX_LEVELS."""
    height, width = image_hw
    scales, scale = [], 1.0
    while len(scales) < MAX_LEVELS and round(width / scale) >= WINDOW_WH[0] and round(height / scale) >= WINDOW_WH[1]:
        scales.append(scale)
        if scale_step <= 1:
            break
        scale *= scale_step
    return scales


def strip_rows(level: ScanLevel, level_height: int) -> int:
    """Rows of the level image a scan of ``level`` computes HOG features on: its window rows plus one window
    height, within the level's ``level_height`` rows."""
    return min(level.last_row + WINDOW_WH[1], level_height) - max(level.first_row, 0)


def window_rows(level_height: int, stride: int) -> np.ndarray:
    """Top rows (level px) of every window position of a level ``level_height`` px tall, padding included."""
    return np.arange(-PADDING_PX, level_height + PADDING_PX - WINDOW_WH[1] + 1, stride)


def scan_plan(image_hw: tuple[int, int], config: HogConfig, intrinsics: Intrinsics | None = None,
              ground: GroundPlane | None = None) -> list[ScanLevel]:
    """The levels and rows a scan of an image of (height, width) px (the detector's input, i.e. after ``upscale``)
    covers. Without ``intrinsics`` and ``ground``: every level (``scale_step``), every row. With them: of the levels
    ``ground_scale_step`` apart, only the rows whose window's
    person box, mapped back to the frame (÷ ``upscale``), would be ``min_height_m``–``max_height_m`` tall standing at
    its foot point (within :func:`gate_heights_m`); levels without such rows are left out."""
    plan = []
    low_m, high_m = gate_heights_m(config)
    gated = intrinsics is not None and ground is not None
    for scale in pyramid_scales(image_hw, config.ground_scale_step if gated else config.scale_step):
        rows = window_rows(round(image_hw[0] / scale), config.win_stride_px)
        if gated:
            _, top, _, height = PERSON_IN_WINDOW
            window_h = WINDOW_WH[1] * scale / config.upscale
            boxes = np.column_stack([np.full(len(rows), intrinsics.cx), rows * scale / config.upscale + top * window_h,
                                     np.ones(len(rows)), np.full(len(rows), height * window_h)])
            with np.errstate(invalid="ignore"):
                metres = standing_heights_m(boxes, intrinsics, ground)
                rows = rows[(metres >= low_m) & (metres <= high_m)]
        if len(rows):
            plan.append(ScanLevel(scale, int(rows.min()), int(rows.max())))
    return plan


class HogDetector:
    """The ``hog`` detector (see the module docstring). ``last_plan``: the levels and rows the last call scanned
    (None: OpenCV's full multi-scale scan)."""

    def __init__(self, config: HogConfig | None = None,
                 geometry: tuple[Intrinsics, GroundPlane] | None = None) -> None:
        """``geometry``: intrinsics and ground plane for frames that carry none (e.g. from the recording's Tsai
        calibration, :meth:`detta_studio.recording.reader.Recording.geometry`)."""
        self.config = config or HogConfig()
        self.geometry = geometry
        self._pool: ThreadPoolExecutor | None = None
        self._hog = cv2.HOGDescriptor()
        self._hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())
        self.last_plan: list[ScanLevel] | None = None
        self._plans: dict[tuple, list[ScanLevel]] = {}

    def scan_level(self, gray: np.ndarray, level: ScanLevel) -> tuple[np.ndarray, np.ndarray]:
        """Windows (N, 4) x, y, w, h in ``gray``'s px and SVM margins (N,) of one level's planned rows (``gray``: the
        detector's grey input image, after ``upscale``)."""
        stride = self.config.win_stride_px
        size = (round(gray.shape[1] / level.scale), round(gray.shape[0] / level.scale))
        image = gray if size == gray.shape[::-1] else cv2.resize(gray, size, interpolation=cv2.INTER_LINEAR_EXACT)
        # The band's rows of the level, reflected by PADDING_PX past the level's borders as OpenCV's padding does.
        first, last = level.first_row, level.last_row
        top = max(first, 0)
        bottom = top + strip_rows(level, size[1])
        strip = cv2.copyMakeBorder(image[top:bottom], top - first, last + WINDOW_WH[1] - bottom, PADDING_PX, PADDING_PX,
                                   cv2.BORDER_REFLECT_101)
        found, weights = self._hog.detect(strip, winStride=(stride, stride), padding=(0, 0))
        if not len(found):
            return np.zeros((0, 4)), np.zeros(0)
        corners = np.asarray(found, np.float64).reshape(-1, 2) + [-PADDING_PX, first]
        window_wh = np.round(np.multiply(WINDOW_WH, level.scale))
        return (np.column_stack([np.round(corners * level.scale), np.broadcast_to(window_wh, (len(corners), 2))]),
                np.asarray(weights, np.float64).reshape(-1))

    def _scan(self, gray: np.ndarray, plan: list[ScanLevel]) -> tuple[np.ndarray, np.ndarray]:
        """The planned levels, spread over OpenCV's thread count as its detectMultiScale does."""
        workers = max(1, min(cv2.getNumThreads(), len(plan)))
        if workers > 1:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="hog")
            results = list(self._pool.map(lambda level: self.scan_level(gray, level), plan))
        else:
            results = [self.scan_level(gray, level) for level in plan]
        if not results:
            return np.zeros((0, 4)), np.zeros(0)
        windows, margins = np.vstack([r[0] for r in results]), np.concatenate([r[1] for r in results])
        # As detectMultiScale does: windows are cut to the image, those left empty dropped.
        low = np.maximum(windows[:, :2], 0)
        high = np.minimum(windows[:, :2] + windows[:, 2:], gray.shape[1::-1])
        inside = (high > low).all(axis=1)
        return np.column_stack([low, high - low])[inside], margins[inside]

    def grey_input(self, frame: Frame) -> np.ndarray:
        """The image the scan runs on: the frame's RGB enlarged by ``upscale``, in grey, (H, W) uint8."""
        image = frame.rgb
        if self.config.upscale != 1.0:
            image = cv2.resize(image, None, fx=self.config.upscale, fy=self.config.upscale, interpolation=cv2.INTER_LINEAR)
        return cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)

    def detect(self, frame: Frame) -> Detections:
        from detta_studio.detect import non_maximum_suppression

        cfg = self.config
        if frame.rgb.size == 0:
            return Detections(np.zeros((0, 4)), np.zeros(0), "hog")
        gray = self.grey_input(frame)
        window_width, window_height = self._hog.winSize
        if gray.shape[0] < window_height or gray.shape[1] < window_width:
            return Detections(np.zeros((0, 4)), np.zeros(0), "hog")  # OpenCV crashes on images smaller than a window
        intrinsics, ground = frame.intrinsics, frame.ground_plane
        if (intrinsics is None or ground is None) and self.geometry is not None:
            intrinsics, ground = self.geometry
        geometry = cfg.ground_gating and intrinsics is not None and ground is not None
        if geometry and cfg.ground_scan:
            key = (gray.shape[:2], intrinsics, ground)  # a recording's frames mostly share one geometry
            if key not in self._plans:
                self._plans = {key: scan_plan(gray.shape[:2], cfg, intrinsics, ground)}
            self.last_plan = self._plans[key]
            windows, margins = self._scan(gray, self.last_plan)
        else:
            self.last_plan = None
            stride = (cfg.win_stride_px, cfg.win_stride_px)
            windows, margins = self._hog.detectMultiScale(gray, winStride=stride, padding=(PADDING_PX, PADDING_PX),
                                                          scale=cfg.scale_step, useMeanshiftGrouping=False, groupThreshold=0)
        windows = np.asarray(windows, dtype=np.float64).reshape(-1, 4) / cfg.upscale
        scores = 1.0 / (1.0 + np.exp(-2.0 * np.asarray(margins, dtype=np.float64).reshape(-1)))
        left, top, width, height = PERSON_IN_WINDOW
        boxes = np.stack([windows[:, 0] + left * windows[:, 2], windows[:, 1] + top * windows[:, 3],
                          width * windows[:, 2], height * windows[:, 3]], axis=1)
        keep = scores >= cfg.min_score
        if geometry and len(boxes):
            low_m, high_m = gate_heights_m(cfg)
            heights = standing_heights_m(boxes, intrinsics, ground)
            keep &= (heights >= low_m) & (heights <= high_m)
        boxes, scores = boxes[keep], scores[keep]
        kept = non_maximum_suppression(boxes, scores, cfg.nms_iou)
        return Detections(boxes[kept], scores[kept], "hog")
