"""Person detectors behind one interface, registered by name, and fusion of several of them.

A detector turns a :class:`~detta_studio.types.Frame` into :class:`~detta_studio.types.Detections`: person boxes
``x, y, w, h`` in pixels (the whole visible person, head to feet) with scores in [0, 1] (``replay``: the stored
file's own scores, on its own scale), so that boxes of different detectors can be compared and fused.
``make_detector("hog,depth", recording, config)`` runs both on every frame and keeps, of boxes overlapping by more
than ``fusion_nms_iou``, the one with the highest score. Detectors read
their input only through :class:`DetectorInputs` (a :class:`~detta_studio.recording.reader.Recording` is one), so
this package imports no recording code.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from detta_studio.detect.depth_upper_body import DepthConfig, DepthUpperBodyDetector
from detta_studio.detect.hog import HogConfig, HogDetector
from detta_studio.detect.replay import ReplayConfig, ReplayDetector
from detta_studio.errors import DettaError
from detta_studio.registry import Registry
from detta_studio.types import Detections, Frame, GroundPlane, Intrinsics


class DetectorInputs(Protocol):
    """What detectors read from their input besides its frames (a recording has both methods)."""

    def geometry(self) -> tuple[Intrinsics, GroundPlane] | None:
        """Camera intrinsics and ground plane for frames without their own (``hog``'s gate), or None."""
        ...

    def stored_detections(self) -> dict[int, Detections]:
        """Detections stored with the input by 0-based frame index (``replay``); DettaError when it has none."""
        ...


class Detector(Protocol):
    """``detect`` once per frame."""

    def detect(self, frame: Frame) -> Detections: ...


@dataclass(frozen=True)
class DetectionConfig:
    """Configuration of every detector; :func:`make_detector` picks the parts for the detectors it builds."""

    hog: HogConfig = field(default_factory=HogConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    fusion_nms_iou: float = 0.5
    """Fusion keeps the best-scoring of boxes overlapping more than this IoU (across and within detectors)."""


def non_maximum_suppression(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Indices (sorted by descending score) of the boxes kept by greedy NMS: a box is dropped when it overlaps a
    better-scoring kept box by more than ``iou_threshold``. (N, 4) ``x, y, w, h`` px, (N,) scores."""
    if len(boxes) == 0:
        return np.zeros(0, np.int64)
    import cv2

    # OpenCV keeps only scores above a non-negative threshold: shift the scores so that all of them pass.
    shifted = (scores - scores.min() + 1.0).tolist()
    kept = cv2.dnn.NMSBoxes(boxes.tolist(), shifted, score_threshold=0.0, nms_threshold=float(iou_threshold))
    kept = np.asarray(kept, dtype=np.int64).reshape(-1)
    return kept[np.argsort(-scores[kept], kind="stable")]


class FusedDetector:
    """Runs several detectors on each frame and merges their boxes with NMS (``source`` = "fused")."""

    def __init__(self, detectors: dict[str, Detector], nms_iou: float) -> None:
        self.detectors = detectors
        self.nms_iou = nms_iou

    def detect(self, frame: Frame) -> Detections:
        results = [detector.detect(frame) for detector in self.detectors.values()]
        boxes = np.concatenate([r.boxes for r in results])
        scores = np.concatenate([r.scores for r in results])
        kept = non_maximum_suppression(boxes, scores, self.nms_iou)
        return Detections(boxes[kept], scores[kept], "fused")


DETECTORS: Registry[Detector] = Registry("detector", DetectionConfig, {
    "hog": lambda config, inputs: HogDetector(config.hog, inputs.geometry() if inputs is not None else None),
    "depth": lambda config, inputs: DepthUpperBodyDetector(config.depth),
    "replay": lambda config, inputs: ReplayDetector.from_inputs(inputs, config.replay),
})
"""Detector name → factory taking a :class:`DetectionConfig` and the :class:`DetectorInputs` or None (``replay``
reads its stored detections, ``hog`` its calibration for frames without their own)."""


def make_detector(spec: str, inputs: DetectorInputs | None = None, config: DetectionConfig | None = None) -> Detector:
    """A detector from a name (``hog``) or comma-separated names (``hog,depth``: fused with NMS)."""
    config = config or DetectionConfig()
    names = [name.strip() for name in spec.split(",") if name.strip()]
    if not names:
        raise DettaError(f"detector spec {spec!r} names no detector (choose from {', '.join(DETECTORS)})")
    unknown = [name for name in names if name not in DETECTORS]
    if unknown:
        raise DettaError(f"unknown detector {', '.join(unknown)} (choose from {', '.join(DETECTORS)})")
    if len(set(names)) != len(names):
        raise DettaError(f"detector spec {spec!r} names a detector twice")
    detectors = {name: DETECTORS.make(name, config, inputs) for name in names}
    if len(detectors) == 1:
        return detectors[names[0]]
    return FusedDetector(detectors, config.fusion_nms_iou)
