"""``online``: Kalman + Hungarian tracking by detection, vectorised over all tracks.

Per frame (one call of :meth:`OnlineTracker.update`), over all N tracks and M detections at once:

1. predict every track's box state ``(cx, cy, w, h)`` px with a constant-velocity Kalman filter over Δt seconds
   (:mod:`detta_studio.track.kalman`);
2. rank every detection's score in the detector's recent score distribution
   (:class:`~detta_studio.track.base.ScoreRanks`: rank r in [0, 1], unchanged by any monotone remap of the scores);
3. association similarity of the candidate pairs: the buffered IoU of a detection and a track's predicted box (both
   grown by ``gate_sigmas`` predicted position standard deviations on each side, so the gate widens with Δt, with
   time lost and with the box's size: :func:`~detta_studio.track.base.gate_pairs`). Strong
   detections (r >= ``weak_rank``) pair with any track at IoU >= ``iou_gate``; weak ones (``min_rank <= r <
   weak_rank``) only continue a confirmed or lost track, at IoU >= ``low_iou_gate`` (ByteTrack's idea: weak
   detections never start a track). Strong pairs carry a bonus larger than any sum of IoUs, so one optimal
   assignment first matches as many strong pairs as possible and gives weak detections only to the tracks left
   over;
4. the assignment maximising the summed similarity (the project's Hungarian solver, per group of conflicting
   pairs: :func:`detta_studio.track.base.assign_pairs`);
5. Kalman correction of matched tracks; unmatched tentative tracks die; unmatched confirmed tracks become LOST
   (bridging: the box is the prediction) and die after ``max_lost_s`` seconds without a detection;
6. unmatched detections with r >= ``confirmed_start_rank`` start confirmed tracks; those with ``start_rank <= r <
   confirmed_start_rank`` start tentative tracks, confirmed when matched again ``confirm_s`` seconds or more after
   their birth (0: at their next match), dropped when unmatched before.

Output: CONFIRMED tracks matched in this frame, and LOST tracks for the first ``report_lost_s`` seconds of their
gap. Ground-plane position and velocity come from a second Kalman filter on the boxes' foot points when the frame
has intrinsics and a ground plane.

All per-track quantities live in one (N, 23) float64 table (columns below): dropping or adding tracks is one array
operation, and the per-frame steps are a fixed number of array operations and compiled (numba) kernels over the
whole table, whatever N.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

from detta_studio.track import kalman
from detta_studio.track.base import (
    Clock,
    MotionConfig,
    ScoreRanks,
    assign_pairs,
    boxes_to_state,
    gate_pairs_compiled,
    ground_positions,
    new_ground_filters,
    state_to_boxes,
    update_ground_filters,
    valid_detections,
)
from detta_studio.types import Detections, Frame, Tracks, TrackState

TENTATIVE, CONFIRMED, LOST = int(TrackState.TENTATIVE), int(TrackState.CONFIRMED), int(TrackState.LOST)

# Columns of the track table.
BOX = slice(0, 11)  # box filter (kalman row layout): cx, cy, w, h (px), their rates (px/s), covariance
GROUND = slice(11, 18)  # ground filter: x, y (m), vx, vy (m/s), covariance; NaN until the first ground measurement
LOST_S, AGE_S, AGE, ID, STATE = 18, 19, 20, 21, 22  # seconds unmatched, seconds since birth, frames since birth
COLUMNS = 23


@dataclass(frozen=True)
class OnlineConfig:
    """Parameters of the ``online`` tracker: score thresholds are ranks in [0, 1] (the fraction of the detector's
    recent scores at or below a score), times are seconds, sizes box heights; the same defaults for every detector
    and frame rate (what they were chosen on: BENCHMARKS.md, "Tracking robustness")."""

    motion: MotionConfig = field(default_factory=MotionConfig)
    """Motion model, gates and life cycle (shared with ``mdl``)."""
    weak_rank: float = 0.3
    """Detections ranked below this are weak: they only continue confirmed or lost tracks."""
    min_rank: float = 0.0
    """Detections ranked below this are not used at all."""
    start_rank: float = 0.65
    """An unmatched detection ranked at or above this starts a tentative track."""
    confirmed_start_rank: float = 0.65
    """An unmatched detection ranked at or above this starts a track that is confirmed at once."""
    low_iou_gate: float = 0.5
    """Minimum buffered IoU between a weak detection and a confirmed or lost track."""
    confirm_s: float = 0.0
    """A tentative track is confirmed when matched this many seconds or more after its birth (0: at its next match)."""


@numba.njit(cache=True)
def association_pairs(table: np.ndarray, boxes: np.ndarray, ranks: np.ndarray, gate_sigmas: float, weak_rank: float,
                      min_rank: float, iou_gate: float, low_iou_gate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The allowed pairs of step 3 (module docstring) between the tracks of ``table`` and detections ``boxes``
    (M, 4) ranked ``ranks`` (M,): (K,) track rows, (K,) detection rows and their similarity — the buffered IoU of
    :func:`~detta_studio.track.base.gate_pairs` (the plain IoU at margin 0, tested equal to
    :func:`detta_studio.geometry.iou_matrix`'s), plus a bonus of ``min(N, M) + 1`` for strong pairs."""
    rows, cols, iou = gate_pairs_compiled(table[:, 0:11], boxes, gate_sigmas, min(iou_gate, low_iou_gate))
    bonus = min(table.shape[0], boxes.shape[0]) + 1.0
    kept = 0
    for k in range(rows.shape[0]):
        rank = ranks[cols[k]]
        strong = rank >= weak_rank
        if rank < min_rank or (not strong and table[rows[k], STATE] == TENTATIVE) or iou[k] < (iou_gate if strong else low_iou_gate):
            continue
        rows[kept], cols[kept], iou[kept] = rows[k], cols[k], iou[k] + (bonus if strong else 0.0)
        kept += 1
    return rows[:kept], cols[:kept], iou[:kept]


@numba.njit(cache=True)
def advance_life_cycle(table: np.ndarray, matched_rows: np.ndarray, confirm_s: float, max_lost_s: float) -> np.ndarray:
    """Step 5's bookkeeping, in place: time lost and state of every track; returns the (N,) alive mask."""
    n = table.shape[0]
    matched = np.zeros(n, np.bool_)
    for row in matched_rows:
        matched[row] = True
    alive = np.empty(n, np.bool_)
    for i in range(n):
        tentative = table[i, STATE] == TENTATIVE
        if matched[i]:
            table[i, LOST_S] = 0.0
            if not tentative or table[i, AGE_S] >= confirm_s:
                table[i, STATE] = CONFIRMED
            alive[i] = True
        else:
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
        """Forgets all tracks, the clock, the score memory and the id counter."""
        self._clock = Clock()
        self._ranks = ScoreRanks()
        self._table = np.zeros((0, COLUMNS))
        self._next_id = 1

    def __len__(self) -> int:
        return len(self._table)

    def update(self, detections: Detections, timestamp_ns: int, frame: Frame | None = None) -> Tracks:
        """Tracks one frame: ``detections`` at ``timestamp_ns``; ``frame`` (optional) gives camera geometry."""
        dt = self._clock.step(timestamp_ns)
        boxes, scores = valid_detections(detections)
        ranks = self._ranks(scores)
        self._predict(dt)
        track_rows, det_rows = self._associate(boxes, ranks)
        ground_xy = ground_positions(boxes, frame)
        self._correct(track_rows, boxes[det_rows], None if ground_xy is None else ground_xy[det_rows])
        starts = ranks >= self.config.start_rank
        starts[det_rows] = False
        if starts.any():
            self._start(boxes[starts], ranks[starts] >= self.config.confirmed_start_rank, None if ground_xy is None else ground_xy[starts])
        return self._output(ground_xy is not None)

    def _predict(self, dt: float) -> None:
        """Step 1."""
        motion = self.config.motion
        table = self._table
        if dt > 0 and len(table):
            kalman.predict(table[:, BOX], dt, motion.accel_std * np.maximum(table[:, 3], 1.0))
            table[:, LOST_S : AGE + 1] += (dt, dt, 1.0)
            if np.isfinite(table[:, GROUND.start]).any():
                kalman.predict(table[:, GROUND], dt, np.full(len(table), motion.ground_accel_std_mps2))

    def _associate(self, boxes: np.ndarray, ranks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Steps 3–4: matched (track rows, detection rows)."""
        cfg = self.config
        pairs = association_pairs(self._table, boxes, ranks, cfg.motion.gate_sigmas, cfg.weak_rank, cfg.min_rank,
                                  cfg.motion.iou_gate, cfg.low_iou_gate)
        return assign_pairs(*pairs, len(self._table), len(boxes))

    def _correct(self, track_rows: np.ndarray, boxes: np.ndarray, ground_xy: np.ndarray | None) -> None:
        """Step 5: Kalman correction with the matched boxes (and their ground positions), life cycles, deletion."""
        cfg = self.config
        table = self._table
        kalman.update(table[:, BOX], track_rows, boxes_to_state(boxes), cfg.motion.meas_std * boxes[:, 3])
        if ground_xy is not None:
            update_ground_filters(table[:, GROUND], track_rows, ground_xy, cfg.motion)  # a view: in place
        alive = advance_life_cycle(table, track_rows, cfg.confirm_s, cfg.motion.max_lost_s)
        if not alive.all():
            self._table = table[alive]

    def _start(self, boxes: np.ndarray, confirmed: np.ndarray, ground_xy: np.ndarray | None) -> None:
        """Step 6: new tracks for the unmatched detections ranked high enough (``confirmed`` (M,) bool: at birth)."""
        self._table = np.concatenate([self._table, self._new_rows(boxes, confirmed, ground_xy)])

    def _new_rows(self, boxes: np.ndarray, confirmed: np.ndarray, ground_xy: np.ndarray | None) -> np.ndarray:
        cfg = self.config
        motion = cfg.motion
        m = len(boxes)
        rows = np.zeros((m, COLUMNS))
        rows[:, BOX] = kalman.initial_rows(boxes_to_state(boxes), motion.meas_std * boxes[:, 3], motion.init_velocity_std * boxes[:, 3])
        rows[:, GROUND] = np.nan if ground_xy is None else new_ground_filters(ground_xy, motion)
        rows[:, ID] = np.arange(self._next_id, self._next_id + m)
        rows[:, STATE] = np.where(confirmed, CONFIRMED, TENTATIVE)
        self._next_id += m
        return rows

    def _output(self, with_ground: bool) -> Tracks:
        table = self._table
        state = table[:, STATE]
        shown = (state == CONFIRMED) | ((state == LOST) & (table[:, LOST_S] <= self.config.motion.report_lost_s))
        rows = table[shown]
        ground_xy = ground_velocity = None
        if with_ground:
            ground_xy, ground_velocity = rows[:, GROUND.start : GROUND.start + 2], rows[:, GROUND.start + 2 : GROUND.start + 4]
        return Tracks(rows[:, ID].astype(np.int64), state_to_boxes(rows[:, 0:4]), rows[:, AGE].astype(np.int64),
                      rows[:, STATE].astype(np.int8), ground_xy, ground_velocity)
