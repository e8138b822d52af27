"""``online``: Kalman + Hungarian tracking by detection, vectorised over all tracks.

Per frame (one call of :meth:`OnlineTracker.update`), with arrays over all N tracks and M detections:

1. predict every track's box state ``(cx, cy, w, h)`` px with a constant-velocity Kalman filter over Δt seconds;
2. first association: detections with score >= ``high_score`` against all tracks, cost ``1 − IoU`` between the
   detection and the predicted box, where the predicted box of a track unseen for τ seconds is enlarged by
   ``1 + lost_box_growth_per_s·τ`` (its position is less certain); the assignment maximising the summed IoU
   over pairs with IoU >= ``iou_gate`` (Hungarian, ``scipy.optimize.linear_sum_assignment``);
3. second association: the remaining confirmed and lost tracks against detections with
   ``low_score <= score < high_score``, gate ``low_iou_gate`` (ByteTrack's idea: weak detections only continue
   tracks, they never start one); both stages are solved as one assignment in which strong pairs come first;
4. Kalman correction of matched tracks; unmatched tentative tracks die; unmatched confirmed tracks become LOST
   (bridging: the box is the prediction) and die after ``max_lost_s`` seconds without a detection;
5. unmatched detections with score >= ``new_track_score`` start TENTATIVE tracks, confirmed after
   ``confirm_hits`` consecutive matches.

Output: CONFIRMED tracks matched in this frame, and LOST tracks for the first ``report_lost_s`` seconds of their
gap. Ground-plane position and velocity come from a second Kalman filter on the boxes' foot points when the frame
has intrinsics and a ground plane.

All per-track quantities live in one (N, 24) float64 table (columns below), so that dropping or adding tracks is
one array operation, and every step is a fixed number of array operations whatever N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from detta_studio.geometry import iou_matrix
from detta_studio.track import kalman
from detta_studio.track.base import Clock, boxes_to_state, ground_positions, state_to_boxes, valid_detections
from detta_studio.types import Detections, Frame, Tracks, TrackState

TENTATIVE, CONFIRMED, LOST = int(TrackState.TENTATIVE), int(TrackState.CONFIRMED), int(TrackState.LOST)

# Columns of the track table.
BOX_X = slice(0, 8)  # cx, cy, w, h (px), then their rates (px/s)
BOX_P = slice(8, 11)  # shared per-dimension covariance of the box filter (kalman module)
GROUND_X = slice(11, 15)  # x, y (m), then vx, vy (m/s) on the ground plane
GROUND_P = slice(15, 18)
LOST_S, HITS, AGE, ID, STATE, HAS_GROUND = 18, 19, 20, 21, 22, 23
DETECTION = slice(24, 28)  # the latest matched detection's box x, y, w, h (px)
COLUMNS = 28


@dataclass(frozen=True)
class OnlineConfig:
    """Parameters of the ``online`` tracker (scores on the detector's scale, times in seconds).

    The defaults were chosen once, for all MOT15 sequences together (see BENCHMARKS.md, "Tracking").
    """

    high_score: float = 0.7
    """Detections at or above this score take part in the first association."""
    low_score: float = 0.3
    """Detections in [low_score, high_score) may only continue a confirmed or lost track."""
    new_track_score: float = 0.95
    """An unmatched detection at or above this score starts a tentative track."""
    iou_gate: float = 0.3
    """Minimum IoU between a detection and a (possibly enlarged) predicted box in the first association."""
    low_iou_gate: float = 0.5
    """Minimum IoU in the second association."""
    confirm_hits: int = 1
    """Consecutive matches that confirm a tentative track (1 = confirmed at birth)."""
    max_lost_s: float = 1.0
    """A confirmed track unmatched for longer than this is deleted."""
    report_lost_s: float = 0.0
    """LOST tracks are reported (with the predicted box) during the first seconds of a gap."""
    lost_box_growth_per_s: float = 0.5
    """Relative enlargement per second of a lost track's predicted box for gating."""
    accel_std: float = 1.0
    """Process noise: acceleration standard deviation in box heights per s² (scales with the person's size)."""
    meas_std: float = 0.05
    """Measurement noise: standard deviation of a detected box's centre and size, in box heights."""
    init_velocity_std: float = 2.0
    """Initial velocity uncertainty of a new track, box heights per s."""
    ground_accel_std_mps2: float = 2.0
    """Process noise of the ground-plane filter, m/s²."""
    ground_meas_std_m: float = 0.3
    """Measurement noise of a foot point projected to the ground, m."""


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


class OnlineTracker:
    """The ``online`` tracker (see the module docstring). Ids start at 1 and belong to this instance."""

    name = "online"

    def __init__(self, config: OnlineConfig | None = None) -> None:
        self.config = config or OnlineConfig()
        self.reset()

    def reset(self) -> None:
        """Forgets all tracks, the clock and the id counter."""
        self._clock = Clock()
        self._table = np.zeros((0, COLUMNS))
        self._next_id = 1

    def __len__(self) -> int:
        return len(self._table)

    # -- one frame ----------------------------------------------------------------------------------------------
    def update(self, detections: Detections, timestamp_ns: int, frame: Frame | None = None) -> Tracks:
        """Tracks one frame: ``detections`` at ``timestamp_ns``; ``frame`` (optional) gives camera geometry."""
        cfg = self.config
        dt = self._clock.step(timestamp_ns)
        boxes, scores = valid_detections(detections)
        table = self._table

        # 1. Predict.
        if dt > 0 and len(table):
            kalman.predict(table[:, BOX_X], table[:, BOX_P], dt, cfg.accel_std * np.maximum(table[:, 3], 1.0))
            table[:, LOST_S : AGE + 1] += (dt, 0.0, 1.0)
            if table[:, HAS_GROUND].any():
                kalman.predict(table[:, GROUND_X], table[:, GROUND_P], dt, np.full(len(table), cfg.ground_accel_std_mps2))

        # 2.–3. Associate.
        track_rows, det_rows = self._associate(boxes, scores)

        # 4. Correct, update life cycles, drop the dead.
        matched_boxes = boxes[det_rows]
        table[track_rows, DETECTION] = matched_boxes
        kalman.update(table[:, BOX_X], table[:, BOX_P], track_rows, boxes_to_state(matched_boxes), cfg.meas_std * matched_boxes[:, 3])
        ground_xy = ground_positions(boxes, frame)
        if ground_xy is not None:
            self._update_ground(track_rows, ground_xy[det_rows])
        matched = np.zeros(len(table), bool)
        matched[track_rows] = True
        tentative = table[:, STATE] == TENTATIVE
        hits = (table[:, HITS] + 1.0) * matched
        table[:, HITS] = hits
        table[:, LOST_S] *= ~matched
        confirmed = matched & (~tentative | (hits >= cfg.confirm_hits))
        table[:, STATE] = np.where(confirmed, CONFIRMED, np.where(matched, TENTATIVE, LOST))
        alive = matched | (~tentative & (table[:, LOST_S] <= cfg.max_lost_s))
        if not alive.all():
            table = table[alive]

        # 5. Start tracks.
        starts = scores >= cfg.new_track_score
        starts[det_rows] = False
        if starts.any():
            table = np.concatenate([table, self._new_rows(boxes[starts], None if ground_xy is None else ground_xy[starts])])
        self._table = table
        return self._output(ground_xy is not None)

    def _associate(self, boxes: np.ndarray, scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both association stages as one assignment; returns matched (track rows, detection rows).

        Strong pairs (score >= high_score, IoU >= iou_gate) carry a bonus larger than any sum of IoUs, so the
        assignment first matches as many strong pairs as possible and uses weak detections (low_score <= score <
        high_score, IoU >= low_iou_gate, never with a tentative track) only for the tracks left over.
        """
        cfg = self.config
        table = self._table
        if len(table) == 0 or len(boxes) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        # Predicted boxes, enlarged while a track is lost.
        size = np.maximum(table[:, 2:4], 1.0) * (1.0 + cfg.lost_box_growth_per_s * table[:, LOST_S : LOST_S + 1])
        iou = iou_matrix(np.concatenate([table[:, 0:2] - size / 2, size], axis=1), boxes)
        strong = scores >= cfg.high_score
        if strong.all():
            return assign(iou, cfg.iou_gate)
        weak = ~strong & (scores >= cfg.low_score)
        allowed = (strong & (iou >= cfg.iou_gate)) | (weak & (iou >= cfg.low_iou_gate) & (table[:, STATE:STATE + 1] != TENTATIVE))
        bonus = float(min(iou.shape) + 1)
        rows, cols = assign(np.where(allowed, iou + bonus * strong, 0.0), cfg.iou_gate * 1e-3)
        return rows, cols

    def _update_ground(self, rows: np.ndarray, ground_xy: np.ndarray) -> None:
        cfg = self.config
        table = self._table
        finite = np.isfinite(ground_xy).all(axis=1)
        rows, ground_xy = rows[finite], ground_xy[finite]
        fresh = table[rows, HAS_GROUND] == 0
        started = rows[fresh]  # first ground measurement of a track: the state starts there
        table[started, 11:13] = ground_xy[fresh]
        table[started, 13:15] = 0.0
        table[started, GROUND_P] = kalman.initial_covariance(np.full(len(started), cfg.ground_meas_std_m), 2.0)
        table[started, HAS_GROUND] = 1.0
        kalman.update(table[:, GROUND_X], table[:, GROUND_P], rows[~fresh], ground_xy[~fresh], np.full(int((~fresh).sum()), cfg.ground_meas_std_m))

    def _new_rows(self, boxes: np.ndarray, ground_xy: np.ndarray | None) -> np.ndarray:
        cfg = self.config
        m = len(boxes)
        rows = np.zeros((m, COLUMNS))
        rows[:, 0:4] = boxes_to_state(boxes)
        rows[:, DETECTION] = boxes
        rows[:, BOX_P] = kalman.initial_covariance(cfg.meas_std * boxes[:, 3], cfg.init_velocity_std * boxes[:, 3])
        if ground_xy is not None:
            known = np.isfinite(ground_xy).all(axis=1)
            rows[known, 11:13] = ground_xy[known]
            rows[known, GROUND_P] = kalman.initial_covariance(np.full(int(known.sum()), cfg.ground_meas_std_m), 2.0)
            rows[:, HAS_GROUND] = known
        rows[:, HITS] = 1
        rows[:, ID] = np.arange(self._next_id, self._next_id + m)
        rows[:, STATE] = CONFIRMED if cfg.confirm_hits <= 1 else TENTATIVE
        self._next_id += m
        return rows

    def _output(self, with_ground: bool) -> Tracks:
        table = self._table
        state = table[:, STATE]
        shown = (state == CONFIRMED) | ((state == LOST) & (table[:, LOST_S] <= self.config.report_lost_s))
        rows = table[shown]
        ground_xy = ground_velocity = None
        if with_ground:
            known = rows[:, HAS_GROUND:HAS_GROUND + 1] > 0
            ground_xy = np.where(known, rows[:, 11:13], np.nan)
            ground_velocity = np.where(known, rows[:, 13:15], np.nan)
        return Tracks(rows[:, ID].astype(np.int64), state_to_boxes(rows[:, 0:4]), rows[:, AGE].astype(np.int64),
                      rows[:, STATE].astype(np.int8), ground_xy, ground_velocity)
