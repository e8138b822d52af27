"""What every tracker shares: cleaning detections, the clock (Δt from timestamps), ground-plane positions.

Bad input handling, the same for all trackers (tested in ``tests/track/test_bad_input.py``):

* detection rows whose box or score is not finite, or whose width or height is <= 0, are dropped before tracking;
* an empty :class:`Detections` is a frame without detections (tracks are predicted, missed, and may be lost);
* a timestamp equal to the previous one (duplicated frame time) gives Δt = 0: no prediction, association and
  correction run on the current state;
* a timestamp earlier than the previous one raises :class:`DettaError` naming both (call ``reset()`` when a clock
  really jumps back, e.g. between recordings).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from detta_studio.errors import DettaError
from detta_studio.geometry import pixels_to_ground
from detta_studio.types import Detections, Frame


def valid_detections(detections: Detections) -> tuple[np.ndarray, np.ndarray]:
    """(boxes (M, 4) px, scores (M,)) of the rows with a finite box and score and positive width and height."""
    boxes, scores = detections.boxes, detections.scores
    keep = np.isfinite(boxes.sum(axis=1) + scores) & (boxes[:, 2] > 0) & (boxes[:, 3] > 0)
    if keep.all():
        return boxes, scores
    return boxes[keep], scores[keep]


class Clock:
    """Turns frame timestamps (ns) into Δt (s) between consecutive updates."""

    def __init__(self) -> None:
        self.last_ns: int | None = None

    def step(self, timestamp_ns: int) -> float:
        """Δt in seconds since the previous call (0 for the first call and for a repeated timestamp)."""
        timestamp_ns = int(timestamp_ns)
        if self.last_ns is None:
            self.last_ns = timestamp_ns
            return 0.0
        if timestamp_ns < self.last_ns:
            raise DettaError(
                f"tracker: timestamp {timestamp_ns} ns is earlier than the previous frame's {self.last_ns} ns "
                "(timestamps must not go backwards; call reset() between recordings)"
            )
        dt = (timestamp_ns - self.last_ns) / 1e9
        self.last_ns = timestamp_ns
        return dt

    def reset(self) -> None:
        self.last_ns = None


def foot_points(boxes: np.ndarray) -> np.ndarray:
    """(N, 4) boxes ``x, y, w, h`` → (N, 2) bottom-centre pixels (where a standing person touches the ground)."""
    return np.stack([boxes[:, 0] + boxes[:, 2] / 2, boxes[:, 1] + boxes[:, 3]], axis=1)


def ground_positions(boxes: np.ndarray, frame: Frame | None) -> np.ndarray | None:
    """(N, 2) ground-plane ``x, y`` metres of the boxes' foot points, or None without intrinsics and ground plane.
    Rows whose foot point lies above the horizon are NaN."""
    if frame is None or frame.intrinsics is None or frame.ground_plane is None:
        return None
    return pixels_to_ground(foot_points(boxes), frame.intrinsics, frame.ground_plane)


def boxes_to_state(boxes: np.ndarray) -> np.ndarray:
    """(N, 4) ``x, y, w, h`` → (N, 4) ``cx, cy, w, h`` (the Kalman position vector of a box, px)."""
    return np.concatenate([boxes[:, :2] + boxes[:, 2:] / 2, boxes[:, 2:]], axis=1)


def state_to_boxes(state: np.ndarray) -> np.ndarray:
    """(N, 4) ``cx, cy, w, h`` → (N, 4) ``x, y, w, h`` (sizes clipped to >= 1 px)."""
    size = np.maximum(state[:, 2:4], 1.0)
    return np.concatenate([state[:, :2] - size / 2, size], axis=1)


def assign(similarity: np.ndarray, minimum: float) -> tuple[np.ndarray, np.ndarray]:
    """Optimal assignment (Hungarian) of rows to columns of an (N, M) similarity matrix, maximising the summed
    similarity over pairs whose similarity is at least ``minimum`` (> 0); other pairs are never matched.

    Returns (rows, cols) int arrays of the matched pairs.
    """
    gated = np.where(similarity >= minimum, similarity, 0.0)
    rows, cols = linear_sum_assignment(gated, maximize=True)
    keep = gated[rows, cols] > 0
    return rows[keep], cols[keep]


def enlarge(boxes: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """(N, 4) boxes ``x, y, w, h`` scaled about their centres by (N,) factors."""
    grow = (factor - 1.0)[:, None] * boxes[:, 2:]
    return np.concatenate([boxes[:, :2] - grow / 2, boxes[:, 2:] + grow], axis=1)
