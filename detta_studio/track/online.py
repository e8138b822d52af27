"""``online``: Kalman + Hungarian tracking by detection, vectorised over all tracks.

Per frame (one call of :meth:`OnlineTracker.update`), over all N tracks and M detections at once:

1. predict every track's box state ``(cx, cy, w, h)`` px with a constant-velocity Kalman filter over Δt seconds
   (:mod:`detta_studio.track.kalman`);
2. association similarity of the candidate pairs: the IoU between a detection and a track's predicted box, the box of a track
   unseen for τ seconds enlarged by ``1 + lost_box_growth_per_s·τ`` (its position is less certain). Strong
   detections (score >= ``high_score``) pair with any track at IoU >= ``iou_gate``; weak ones
   (``low_score <= score < high_score``) only continue a confirmed or lost track, at IoU >= ``low_iou_gate``
   (ByteTrack's idea: weak detections never start a track). Strong pairs carry a bonus larger than any sum of
   IoUs, so one optimal assignment first matches as many strong pairs as possible and gives weak detections
   only to the tracks left over;
3. the assignment maximising the summed similarity (Hungarian, ``scipy.optimize.linear_sum_assignment``, per
   group of conflicting pairs: :func:`detta_studio.track.base.assign_pairs`);
4. Kalman correction of matched tracks; unmatched tentative tracks die; unmatched confirmed tracks become LOST
   (bridging: the box is the prediction) and die after ``max_lost_s`` seconds without a detection;
5. unmatched detections with score >= ``new_track_score`` start tracks, confirmed after ``confirm_hits``
   consecutive matches (1: at once).

Output: CONFIRMED tracks matched in this frame, and LOST tracks for the first ``report_lost_s`` seconds of their
gap. Ground-plane position and velocity come from a second Kalman filter on the boxes' foot points when the frame
has intrinsics and a ground plane.

All per-track quantities live in one (N, 24) float64 table (columns below): dropping or adding tracks is one array
operation, and the per-frame steps are a fixed number of array operations and compiled (numba) kernels over the
whole table, whatever N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from detta_studio.track import kalman
from detta_studio.track.base import Clock, assign_pairs, boxes_to_state, ground_positions, state_to_boxes, valid_detections
from detta_studio.types import Detections, Frame, Tracks, TrackState

TENTATIVE, CONFIRMED, LOST = int(TrackState.TENTATIVE), int(TrackState.CONFIRMED), int(TrackState.LOST)

# Columns of the track table.
BOX = slice(0, 11)  # box filter (kalman row layout): cx, cy, w, h (px), their rates (px/s), covariance
GROUND = slice(11, 18)  # ground filter: x, y (m), vx, vy (m/s), covariance
LOST_S, HITS, AGE, ID, STATE, HAS_GROUND = 18, 19, 20, 21, 22, 23
COLUMNS = 24


@dataclass(frozen=True)
class OnlineConfig:
    """Parameters of the ``online`` tracker (scores on the detector's scale, times in seconds).

    The defaults were chosen once, for all MOT15 sequences together (see BENCHMARKS.md, "Tracking").
    """

    high_score: float = 0.7
    """Strong detections: at or above this score (they may start and continue any track)."""
    low_score: float = 0.3
    """Detections in [low_score, high_score) may only continue a confirmed or lost track."""
    new_track_score: float = 0.95
    """An unmatched detection at or above this score starts a tentative track."""
    iou_gate: float = 0.3
    """Minimum IoU between a strong detection and a (possibly enlarged) predicted box."""
    low_iou_gate: float = 0.5
    """Minimum IoU between a weak detection and a confirmed or lost track's predicted box."""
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


@numba.njit(cache=True)
def association_pairs(table: np.ndarray, boxes: np.ndarray, scores: np.ndarray, growth_per_s: float, high_score: float,
                      low_score: float, iou_gate: float, low_iou_gate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The allowed pairs of step 2 (module docstring): (K,) track rows, (K,) detection rows and their similarity —
    the IoU (:func:`detta_studio.geometry.iou_matrix`'s, tested equal), plus a bonus of ``min(N, M) + 1`` for
    strong pairs.

    Only boxes that can overlap are compared: detections sorted by their left edge, each track looks at those whose
    left edge lies within its horizontal reach, so the cost grows with the number of nearby pairs, not N × M.
    """
    n, m = table.shape[0], boxes.shape[0]
    capacity = 4 * (n + m) + 16
    pair_rows, pair_cols, pair_values = np.empty(capacity, np.int64), np.empty(capacity, np.int64), np.empty(capacity)
    count = 0
    if n == 0 or m == 0:
        return pair_rows[:0], pair_cols[:0], pair_values[:0]
    order = np.argsort(boxes[:, 0])
    lefts = boxes[order, 0]
    widest = boxes[:, 2].max()
    bonus = min(n, m) + 1.0
    for i in range(n):
        growth = 1.0 + growth_per_s * table[i, LOST_S]
        width, height = max(table[i, 2], 1.0) * growth, max(table[i, 3], 1.0) * growth
        left, top = table[i, 0] - width / 2, table[i, 1] - height / 2
        tentative = table[i, STATE] == TENTATIVE
        first = np.searchsorted(lefts, left - widest)
        last = np.searchsorted(lefts, left + width, side="right")
        for k in range(first, last):
            j = order[k]
            strong = scores[j] >= high_score
            if scores[j] < low_score or (tentative and not strong):
                continue
            overlap_w = min(left + width, boxes[j, 0] + boxes[j, 2]) - max(left, boxes[j, 0])
            overlap_h = min(top + height, boxes[j, 1] + boxes[j, 3]) - max(top, boxes[j, 1])
            if overlap_w <= 0 or overlap_h <= 0:
                continue
            intersection = overlap_w * overlap_h
            iou = intersection / (width * height + boxes[j, 2] * boxes[j, 3] - intersection)
            if strong and iou >= iou_gate:
                value = iou + bonus
            elif not strong and iou >= low_iou_gate:
                value = iou
            else:
                continue
            if count == capacity:
                capacity *= 2
                pair_rows, pair_cols, pair_values = (np.concatenate((pair_rows, np.empty(capacity - count, np.int64))),
                                                     np.concatenate((pair_cols, np.empty(capacity - count, np.int64))),
                                                     np.concatenate((pair_values, np.empty(capacity - count))))
            pair_rows[count], pair_cols[count], pair_values[count] = i, j, value
            count += 1
    return pair_rows[:count], pair_cols[:count], pair_values[:count]


@numba.njit(cache=True)
def advance_life_cycle(table: np.ndarray, matched_rows: np.ndarray, confirm_hits: int, max_lost_s: float) -> np.ndarray:
    """Step 4's bookkeeping, in place: hits, time lost and state of every track; returns the (N,) alive mask."""
    n = table.shape[0]
    matched = np.zeros(n, np.bool_)
    for row in matched_rows:
        matched[row] = True
    alive = np.empty(n, np.bool_)
    for i in range(n):
        tentative = table[i, STATE] == TENTATIVE
        if matched[i]:
            table[i, HITS] += 1.0
            table[i, LOST_S] = 0.0
            if not tentative or table[i, HITS] >= confirm_hits:
                table[i, STATE] = CONFIRMED
            alive[i] = True
        else:
            table[i, HITS] = 0.0
            if not tentative:
                table[i, STATE] = LOST
            alive[i] = not tentative and table[i, LOST_S] <= max_lost_s
    return alive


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

    def update(self, detections: Detections, timestamp_ns: int, frame: Frame | None = None) -> Tracks:
        """Tracks one frame: ``detections`` at ``timestamp_ns``; ``frame`` (optional) gives camera geometry."""
        dt = self._clock.step(timestamp_ns)
        boxes, scores = valid_detections(detections)
        self._predict(dt)
        track_rows, det_rows = self._associate(boxes, scores)
        ground_xy = ground_positions(boxes, frame)
        self._correct(track_rows, boxes[det_rows], None if ground_xy is None else ground_xy[det_rows])
        starts = scores >= self.config.new_track_score
        starts[det_rows] = False
        if starts.any():
            self._start(boxes[starts], None if ground_xy is None else ground_xy[starts])
        return self._output(ground_xy is not None)

    def _predict(self, dt: float) -> None:
        """Step 1."""
        cfg = self.config
        table = self._table
        if dt > 0 and len(table):
            kalman.predict(table[:, BOX], dt, cfg.accel_std * np.maximum(table[:, 3], 1.0))
            table[:, LOST_S : AGE + 1] += (dt, 0.0, 1.0)
            if table[:, HAS_GROUND].any():
                kalman.predict(table[:, GROUND], dt, np.full(len(table), cfg.ground_accel_std_mps2))

    def _associate(self, boxes: np.ndarray, scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Steps 2–3: matched (track rows, detection rows)."""
        cfg = self.config
        pairs = association_pairs(self._table, boxes, scores, cfg.lost_box_growth_per_s, cfg.high_score, cfg.low_score,
                                  cfg.iou_gate, cfg.low_iou_gate)
        return assign_pairs(*pairs, len(self._table), len(boxes))

    def _correct(self, track_rows: np.ndarray, boxes: np.ndarray, ground_xy: np.ndarray | None) -> None:
        """Step 4: Kalman correction with the matched boxes (and their ground positions), life cycles, deletion."""
        cfg = self.config
        table = self._table
        kalman.update(table[:, BOX], track_rows, boxes_to_state(boxes), cfg.meas_std * boxes[:, 3])
        if ground_xy is not None:
            self._update_ground(track_rows, ground_xy)
        alive = advance_life_cycle(table, track_rows, cfg.confirm_hits, cfg.max_lost_s)
        if not alive.all():
            self._table = table[alive]

    def _start(self, boxes: np.ndarray, ground_xy: np.ndarray | None) -> None:
        """Step 5: new tracks for the unmatched strong detections."""
        self._table = np.concatenate([self._table, self._new_rows(boxes, ground_xy)])

    def _update_ground(self, rows: np.ndarray, ground_xy: np.ndarray) -> None:
        cfg = self.config
        table = self._table
        finite = np.isfinite(ground_xy).all(axis=1)
        rows, ground_xy = rows[finite], ground_xy[finite]
        fresh = table[rows, HAS_GROUND] == 0
        started = rows[fresh]  # first ground measurement of a track: its filter starts there
        table[started, GROUND] = kalman.initial_rows(ground_xy[fresh], cfg.ground_meas_std_m, 2.0)
        table[started, HAS_GROUND] = 1.0
        kalman.update(table[:, GROUND], rows[~fresh], ground_xy[~fresh], np.full(int((~fresh).sum()), cfg.ground_meas_std_m))

    def _new_rows(self, boxes: np.ndarray, ground_xy: np.ndarray | None) -> np.ndarray:
        cfg = self.config
        m = len(boxes)
        rows = np.zeros((m, COLUMNS))
        rows[:, BOX] = kalman.initial_rows(boxes_to_state(boxes), cfg.meas_std * boxes[:, 3], cfg.init_velocity_std * boxes[:, 3])
        if ground_xy is not None:
            known = np.isfinite(ground_xy).all(axis=1)
            rows[known, GROUND] = kalman.initial_rows(ground_xy[known], cfg.ground_meas_std_m, 2.0)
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
            known = rows[:, HAS_GROUND : HAS_GROUND + 1] > 0
            ground_xy = np.where(known, rows[:, 11:13], np.nan)
            ground_velocity = np.where(known, rows[:, 13:15], np.nan)
        return Tracks(rows[:, ID].astype(np.int64), state_to_boxes(rows[:, 0:4]), rows[:, AGE].astype(np.int64),
                      rows[:, STATE].astype(np.int8), ground_xy, ground_velocity)
