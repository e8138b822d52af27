"""Attribute metrics against ground truth, their accumulators and IoU matching: PCKh per joint group and pixel
offset for skeletons; PCO and mean angular error ("angular offset") for head orientation. Low in the layers (on
``types`` and ``geometry`` only), so viewers, training and evaluation share them. The paper's definitions:

* **PCKh@alpha**: a visible ground-truth joint is correct when the prediction lies within ``alpha`` times the
  person's head segment length (``head_size_px``) of it; alpha = 0.5. A missing prediction counts as wrong.
  Reported per joint group (:data:`JOINT_GROUPS`) and as the mean over the 8 joints, in percent.
* **offset_px**: mean Euclidean distance (px) between predicted and visible ground-truth joints, over joints
  that have a prediction (overall and per joint group).
* **PCO@45°**: share of heads whose absolute angular error (wrapped to [0, 180°]) is at most 45°, in percent.
* **mae_deg**: mean absolute angular error in degrees (the paper's "offset" for heads).

Accumulators sum over frames and people; ``result()`` returns plain dicts ready for JSON.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from detta_studio.geometry import iou_matrix, wrap_angle
from detta_studio.types import JOINT_GROUPS, JOINT_NAMES


def match_by_iou(predicted_boxes: np.ndarray, truth_boxes: np.ndarray, min_iou: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one matching of predicted to ground-truth boxes (``x, y, w, h``) maximising total IoU, pairs with
    IoU >= ``min_iou`` kept. Returns (predicted rows, truth rows), equal-length int arrays."""
    if len(predicted_boxes) == 0 or len(truth_boxes) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    overlap = iou_matrix(predicted_boxes, truth_boxes)
    rows, cols = linear_sum_assignment(-overlap)
    keep = overlap[rows, cols] >= min_iou
    return rows[keep].astype(np.int64), cols[keep].astype(np.int64)


def angular_error_rad(predicted_rad: np.ndarray, truth_rad: np.ndarray) -> np.ndarray:
    """Absolute angular difference in [0, pi], elementwise."""
    return np.abs(wrap_angle(np.asarray(predicted_rad) - np.asarray(truth_rad)))


def pckh_hits(predicted_px: np.ndarray, predicted_valid: np.ndarray, truth_px: np.ndarray, truth_visible: np.ndarray,
              head_size_px: np.ndarray, alpha: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Elementwise PCKh on any leading shape (..., J): ``predicted_px``/``truth_px`` (..., J, 2) px,
    ``predicted_valid``/``truth_visible`` (..., J) bool, ``head_size_px`` (...,) px.

    Returns ``(hit, counted, distance_px, measured)``, each (..., J): ``counted`` = a visible truth joint of a person
    with a finite head size; ``hit`` = counted and predicted within ``alpha`` · head size; ``distance_px`` (0 where
    no prediction); ``measured`` = counted and predicted (what offsets average over)."""
    head = np.asarray(head_size_px, dtype=np.float64)[..., None]
    counted = np.asarray(truth_visible, bool) & np.isfinite(head) & (head > 0)
    valid = np.asarray(predicted_valid, bool) & np.isfinite(predicted_px).all(axis=-1)
    distance = np.linalg.norm(np.where(valid[..., None], predicted_px, 0.0) - truth_px, axis=-1)
    hit = valid & (distance <= alpha * head) & counted
    return hit, counted, distance, counted & valid


class SkeletonAccumulator:
    """Sums PCKh hits and pixel offsets over frames. Joint order :data:`JOINT_NAMES`."""

    def __init__(self, alpha: float = 0.5) -> None:
        self.alpha = alpha
        n = len(JOINT_NAMES)
        self.correct = np.zeros(n, np.int64)
        self.total = np.zeros(n, np.int64)
        self.offset_sum = np.zeros(n)  # per joint, px
        self.offset_count = np.zeros(n, np.int64)

    def add(self, predicted_px: np.ndarray, predicted_valid: np.ndarray, truth_px: np.ndarray, truth_visible: np.ndarray,
            head_size_px: np.ndarray) -> None:
        """Adds M matched people: ``predicted_px``/``truth_px`` (M, 8, 2) px, ``predicted_valid`` (M, 8) bool (False =
        no prediction), ``truth_visible`` (M, 8) bool, ``head_size_px`` (M,) px. People without a finite head size
        are left out."""
        predicted_px = np.asarray(predicted_px, dtype=np.float64).reshape(-1, len(JOINT_NAMES), 2)
        truth_px = np.asarray(truth_px, dtype=np.float64).reshape(-1, len(JOINT_NAMES), 2)
        hit, counted, distance, measured = pckh_hits(predicted_px, predicted_valid, truth_px, truth_visible, head_size_px, self.alpha)
        self.correct += hit.sum(axis=0)
        self.total += counted.sum(axis=0)
        self.offset_sum += np.where(measured, distance, 0.0).sum(axis=0)
        self.offset_count += measured.sum(axis=0)

    def state(self) -> dict:
        """The sums as plain JSON types (per joint: correct, counted, offset sum px, offsets counted); see
        :meth:`from_state`. Pooling people over runs = merging their states."""
        return {"alpha": self.alpha, "correct": self.correct.tolist(), "total": self.total.tolist(),
                "offset_sum": self.offset_sum.tolist(), "offset_count": self.offset_count.tolist()}

    @classmethod
    def from_state(cls, state: dict) -> SkeletonAccumulator:
        accumulator = cls(state["alpha"])
        accumulator.merge_state(state)
        return accumulator

    def merge_state(self, state: dict) -> None:
        """Adds the sums of another accumulator's :meth:`state` (same alpha) to these."""
        if state["alpha"] != self.alpha:
            raise ValueError(f"cannot pool PCKh@{state['alpha']} into PCKh@{self.alpha}")
        self.correct += np.asarray(state["correct"], np.int64)
        self.total += np.asarray(state["total"], np.int64)
        self.offset_sum += np.asarray(state["offset_sum"], np.float64)
        self.offset_count += np.asarray(state["offset_count"], np.int64)

    def result(self) -> dict:
        """``{"pckh": {group: %, ..., "mean": %}, "pckh_per_joint": {joint: %}, "offset_px": px,
        "offset_px_per_group": {group: px}, "n": joints}``."""
        def percent(correct: np.ndarray, total: np.ndarray) -> float | None:
            return float(100.0 * correct.sum() / total.sum()) if total.sum() else None

        def offset(rows: list[int]) -> float | None:
            count = self.offset_count[rows].sum()
            return float(self.offset_sum[rows].sum() / count) if count else None

        groups = {name: percent(self.correct[list(rows)], self.total[list(rows)]) for name, rows in JOINT_GROUPS.items()}
        groups["mean"] = percent(self.correct, self.total)
        return {
            "pckh": groups,
            "pckh_per_joint": {name: percent(self.correct[[i]], self.total[[i]]) for i, name in enumerate(JOINT_NAMES)},
            "offset_px": offset(list(range(len(JOINT_NAMES)))),
            "offset_px_per_group": {name: offset(list(rows)) for name, rows in JOINT_GROUPS.items()},
            "n": int(self.total.sum()),
        }


class OrientationAccumulator:
    """Sums head-orientation errors over frames."""

    def __init__(self, threshold_deg: float = 45.0) -> None:
        self.threshold_rad = np.deg2rad(threshold_deg)
        self.errors: list[np.ndarray] = []

    def add(self, predicted_rad: np.ndarray, truth_rad: np.ndarray) -> None:
        """Adds matched (M,) predictions and ground truth, radians; NaN ground truth is left out, a NaN prediction
        counts as a miss (error pi)."""
        truth = np.asarray(truth_rad, dtype=np.float64).reshape(-1)
        predicted = np.asarray(predicted_rad, dtype=np.float64).reshape(-1)
        keep = np.isfinite(truth)
        error = angular_error_rad(np.where(np.isfinite(predicted), predicted, truth + np.pi), truth)
        self.errors.append(error[keep])

    def state(self) -> dict:
        """Every error so far (rad) and the threshold, as plain JSON types; see :meth:`from_state`."""
        errors = np.concatenate(self.errors) if self.errors else np.zeros(0)
        return {"threshold_deg": float(np.rad2deg(self.threshold_rad)), "errors_rad": errors.tolist()}

    @classmethod
    def from_state(cls, state: dict) -> OrientationAccumulator:
        accumulator = cls(state["threshold_deg"])
        accumulator.merge_state(state)
        return accumulator

    def merge_state(self, state: dict) -> None:
        """Appends the errors of another accumulator's :meth:`state` (same threshold) to these."""
        if not np.isclose(np.deg2rad(state["threshold_deg"]), self.threshold_rad):
            raise ValueError(f"cannot pool PCO@{state['threshold_deg']}° into PCO@{np.rad2deg(self.threshold_rad)}°")
        self.errors.append(np.asarray(state["errors_rad"], np.float64))

    def result(self) -> dict:
        """``{"pco": %, "mae_deg": degrees, "n": heads}``."""
        errors = np.concatenate(self.errors) if self.errors else np.zeros(0)
        if len(errors) == 0:
            return {"pco": None, "mae_deg": None, "n": 0}
        return {
            "pco": float(100.0 * np.mean(errors <= self.threshold_rad + 1e-12)),
            "mae_deg": float(np.rad2deg(errors).mean()),
            "n": int(len(errors)),
        }
