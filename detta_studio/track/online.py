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
   weak_rank``) only continue an existing track, at IoU >= the weak gate (ByteTrack's idea: weak detections
   never start a track): ``low_iou_gate`` or, if higher, the ``weak_fit_quantile`` quantile of the buffered IoUs of
   the recent matches of confirmed tracks to strong detections (a weak box must fit its track about as well as
   nearly every strong one does, whatever the detector and the frame rate). Strong pairs carry a bonus larger than any sum of IoUs, so one optimal
   assignment first matches as many strong pairs as possible and gives weak detections only to the tracks left
   over. Where frames are given (appearance), competing pairs — a track with several candidate detections or a
   detection with several candidate tracks — whose colour histograms (torso hue × saturation,
   :func:`~detta_studio.track.base.colour_histograms`) are more than ``appearance_gate`` apart in Bhattacharyya
   distance are not allowed; histograms are computed only for such pairs and for the steps below, never for every
   detection;
4. the assignment maximising the summed similarity (the project's Hungarian solver, per group of conflicting
   pairs: :func:`detta_studio.track.base.assign_pairs`);
   With frames, re-identification: unmatched detections that would start a track (step 6) are first offered to
   the unmatched confirmed or lost tracks that have a histogram, within the same buffered-IoU gate (wide after a
   long gap) and at most ``reid_gate`` apart in appearance (optimal assignment on the distance);
5. Kalman correction of matched tracks; a matched track's running histogram takes in its detection's when it is
   ``appearance_refresh_s`` old (so about once a second per track); a tentative track is confirmed when matched
   to a detection with r >= ``confirmed_start_rank`` or once it is ``confirm_s`` seconds old; unmatched tentative
   tracks die; unmatched
   confirmed tracks become LOST (bridging: the box is the prediction) and die after ``max_lost_s`` seconds without
   a detection — ``reid_s`` seconds when they have a histogram, but after ``max_lost_s`` they are only matched by
   re-identification;
6. unmatched detections with r >= ``confirmed_start_rank`` start confirmed tracks; those with ``start_rank <= r <
   confirmed_start_rank`` start tentative tracks unless they overlap a detection matched in this frame at IoU >=
   ``tentative_overlap`` (a second box on a tracked person). So a person is tracked from the first detection that
   ranks high in the detector's distribution, or after ``confirm_s`` seconds of detections in every frame, whatever
   their ranks: one rule for detectors whose lower-ranked detections are mostly false and for those whose
   detections are nearly all true.

Output: CONFIRMED tracks matched in this frame, and LOST tracks for the first ``report_lost_s`` seconds of their
gap. Ground-plane position and velocity come from a second Kalman filter on the boxes' foot points when the frame
has intrinsics and a ground plane.

All per-track quantities, the histogram included, live in one (N, 56) float64 table (columns below): dropping or adding tracks is one array
operation, and the per-frame steps are a fixed number of array operations and compiled (numba) kernels over the
whole table, whatever N.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

from detta_studio.geometry import iou_matrix
from detta_studio.track import kalman
from detta_studio.track.base import (
    HISTOGRAM_BINS,
    Clock,
    MotionConfig,
    ScoreRanks,
    assign_pairs,
    colour_histograms_compiled,
    gate_pairs_compiled,
    ground_positions,
    new_ground_filters,
    pixel_channels,
    update_ground_filters,
    valid_detections,
)
from detta_studio.types import Detections, Frame, Tracks, TrackState

TENTATIVE, CONFIRMED, LOST = int(TrackState.TENTATIVE), int(TrackState.CONFIRMED), int(TrackState.LOST)

# Columns of the track table.
BOX = slice(0, 11)  # box filter (kalman row layout): cx, cy, w, h (px), their rates (px/s), covariance
GROUND = slice(11, 18)  # ground filter: x, y (m), vx, vy (m/s), covariance; NaN until the first ground measurement
LOST_S, AGE_S, AGE, ID, STATE = 18, 19, 20, 21, 22  # seconds unmatched, seconds since birth, frames since birth
APPEARANCE_S = 23  # seconds since the colour histogram was last refreshed (inf: the track has none)
HISTOGRAM = slice(24, 24 + int(np.prod(HISTOGRAM_BINS)))  # the track's running colour histogram (sums to 1)
COLUMNS = HISTOGRAM.stop

FIT_MEMORY = 500
"""Matches of confirmed tracks to strong detections remembered for the weak gate (``weak_fit_quantile``)."""
FIT_REFRESH_FRAMES = 10
"""The weak gate is recomputed every this many frames, once :data:`FIT_MIN_MATCHES` matches are remembered."""
FIT_MIN_MATCHES = 50
"""Until this many strong matches are remembered the weak gate is ``low_iou_gate``."""


@dataclass(frozen=True)
class OnlineConfig:
    """Parameters of the ``online`` tracker: score thresholds are ranks in [0, 1] (the fraction of the detector's
    recent scores at or below a score), times are seconds, sizes box heights; the same defaults for every detector
    and frame rate (what they were chosen on: BENCHMARKS.md, "Tracking robustness")."""

    motion: MotionConfig = field(default_factory=MotionConfig)
    """Motion model, gates and life cycle (shared with ``mdl``)."""
    weak_rank: float = 0.3
    """Detections ranked below this are weak: they only continue existing tracks."""
    min_rank: float = 0.0
    """Detections ranked below this are not used at all."""
    start_rank: float = 0.3
    """An unmatched detection ranked at or above this (and below ``confirmed_start_rank``) starts a tentative track,
    unless it overlaps a detection matched in this frame at IoU >= ``tentative_overlap``."""
    confirmed_start_rank: float = 0.65
    """An unmatched detection ranked at or above this starts a track that is confirmed at once; a tentative track
    matched to a detection ranked this high is confirmed at once."""
    tentative_overlap: float = 0.2
    """A detection overlapping a detection matched in this frame at this IoU or more starts no tentative track."""
    low_iou_gate: float = 0.5
    """Minimum buffered IoU between a weak detection and a track."""
    weak_fit_quantile: float = 0.05
    """The weak gate is the higher of ``low_iou_gate`` and this quantile of the buffered IoUs of the last
    :data:`FIT_MEMORY` matches of confirmed tracks to strong detections (0: ``low_iou_gate`` alone). A detector
    whose weak boxes fit their tracks worse than its strong ones (HOG's badly sized low-scoring boxes) gets a
    stricter gate than one whose weak boxes are occluded people; the quantile follows the frame rate by itself."""
    confirm_s: float = 0.5
    """A tentative track matched in every frame is confirmed once it is this many seconds old (unmatched once, it
    dies): evidence in time that starts a track whatever its detections' ranks."""
    appearance_gate: float = 0.5
    """Where frames are given: a track and a detection competing with others (a track with two candidate
    detections or a detection with two candidate tracks) are not paired when the Bhattacharyya distance of their
    colour histograms exceeds this."""
    reid_gate: float = 0.4
    """Where frames are given: a lost track is re-identified by a new detection in its gate whose histogram is at
    most this Bhattacharyya distance from the track's."""
    reid_s: float = 3.0
    """A lost track with a colour histogram can be re-identified for this many seconds after its last detection
    (tracks without one are deleted after ``motion.max_lost_s``)."""
    appearance_refresh_s: float = 1.0
    """A matched track's histogram is refreshed from its detection when it is this many seconds old."""
    appearance_rate: float = 0.3
    """Weight of a refreshed detection histogram in the track's running histogram."""


@numba.njit(cache=True)
def association_pairs(table: np.ndarray, boxes: np.ndarray, ranks: np.ndarray, gate_sigmas: float, weak_rank: float,
                      min_rank: float, iou_gate: float, low_iou_gate: float, max_lost_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The allowed pairs of step 3 (module docstring) between the tracks of ``table`` lost for at most
    ``max_lost_s`` and detections ``boxes`` (M, 4) ranked ``ranks`` (M,): (K,) track rows, (K,) detection rows and
    their similarity — the buffered IoU of :func:`~detta_studio.track.base.gate_pairs` (the plain IoU at margin 0,
    tested equal to :func:`detta_studio.geometry.iou_matrix`'s), plus a bonus of ``min(N, M) + 1`` for strong pairs."""
    rows, cols, iou = gate_pairs_compiled(table[:, 0:11], boxes, gate_sigmas, min(iou_gate, low_iou_gate))
    bonus = min(table.shape[0], boxes.shape[0]) + 1.0
    kept = 0
    for k in range(rows.shape[0]):
        rank = ranks[cols[k]]
        strong = rank >= weak_rank
        if (rank < min_rank or table[rows[k], LOST_S] > max_lost_s
                or iou[k] < (iou_gate if strong else low_iou_gate)):
            continue
        rows[kept], cols[kept], iou[kept] = rows[k], cols[k], iou[k] + (bonus if strong else 0.0)
        kept += 1
    return rows[:kept], cols[:kept], iou[:kept]


@numba.njit(cache=True)
def remember_strong_fits(memory: np.ndarray, written: int, table: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                         similarity: np.ndarray, matched_rows: np.ndarray, matched_cols: np.ndarray, bonus: float,
                         detections: int) -> int:
    """In place: the buffered IoUs of this frame's matches (``matched_rows``, ``matched_cols``) of confirmed tracks
    to strong detections — the candidate pairs (``rows``, ``cols``, ``similarity``) of
    :func:`association_pairs`, strong where the similarity carries ``bonus`` — written into the ring ``memory``
    (F,) after the ``written`` values written so far; returns the new count written."""
    track_of = np.full(detections, -1, np.int64)
    for k in range(matched_rows.shape[0]):
        track_of[matched_cols[k]] = matched_rows[k]
    for k in range(rows.shape[0]):
        if track_of[cols[k]] == rows[k] and similarity[k] > bonus and table[rows[k], STATE] == CONFIRMED:
            memory[written % memory.shape[0]] = similarity[k] - bonus
            written += 1
    return written


@numba.njit(cache=True)
def quantile(values: np.ndarray, q: float) -> float:
    """``np.quantile(values, q)`` (linear interpolation, the same arithmetic, so the same float), compiled: numpy's
    costs about 100 µs on 500 values."""
    ordered = np.sort(values)
    position = (ordered.shape[0] - 1) * q
    below = int(np.floor(position))
    above = min(below + 1, ordered.shape[0] - 1)
    fraction = position - below
    low, high = ordered[below], ordered[above]
    difference = high - low
    return low + difference * fraction if fraction < 0.5 else high - difference * (1.0 - fraction)


@numba.njit(cache=True)
def predict_table(table: np.ndarray, dt: float, accel_std: float, ground_accel_std: float) -> None:
    """Step 1, in place: both Kalman filters of every track (columns BOX and GROUND) advanced by ``dt`` seconds (box process noise
    ``accel_std`` box heights/s², ground ``ground_accel_std`` m/s²) and the track's clocks advanced."""
    n = table.shape[0]
    if dt <= 0 or n == 0:
        return
    kalman.predict(table[:, 0:11], dt, accel_std * np.maximum(table[:, 3], 1.0))
    kalman.predict(table[:, 11:18], dt, np.full(n, ground_accel_std))  # NaN rows (no ground filter) stay NaN
    for i in range(n):
        table[i, LOST_S] += dt
        table[i, AGE_S] += dt
        table[i, AGE] += 1.0
        table[i, APPEARANCE_S] += dt


@numba.njit(cache=True)
def advance_life_cycle(table: np.ndarray, matched_rows: np.ndarray, confirming: np.ndarray, confirm_s: float,
                       max_lost_s: float, reid_s: float) -> np.ndarray:
    """Step 5's bookkeeping, in place: time lost and state of every track; returns the (N,) alive mask (a lost track
    lives ``max_lost_s``, or ``reid_s`` when it has a colour histogram). ``confirming`` (M,) bool: the detection
    matched to ``matched_rows[k]`` ranks high enough to confirm a tentative track at once."""
    n = table.shape[0]
    matched = np.zeros(n, np.bool_)
    confirmed_now = np.zeros(n, np.bool_)
    for k in range(matched_rows.shape[0]):
        matched[matched_rows[k]] = True
        confirmed_now[matched_rows[k]] = confirming[k]
    alive = np.empty(n, np.bool_)
    for i in range(n):
        tentative = table[i, STATE] == TENTATIVE
        if matched[i]:
            table[i, LOST_S] = 0.0
            if not tentative or confirmed_now[i] or table[i, AGE_S] >= confirm_s:
                table[i, STATE] = CONFIRMED
            alive[i] = True
        else:
            if not tentative:
                table[i, STATE] = LOST
            lifetime = reid_s if np.isfinite(table[i, APPEARANCE_S]) else max_lost_s
            alive[i] = not tentative and table[i, LOST_S] <= lifetime
    return alive


@numba.njit(cache=True)
def shown_tracks(table: np.ndarray, report_lost_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The tracks to output — confirmed ones, and lost ones for ``report_lost_s`` seconds — as (K,) ids, (K, 4)
    boxes ``x, y, w, h`` px (:func:`~detta_studio.track.base.state_to_boxes` of the box state), (K,) ages in
    frames, (K,) states and (K,) their table rows."""
    shown = np.empty(table.shape[0], np.int64)
    count = 0
    for i in range(table.shape[0]):
        if table[i, STATE] == CONFIRMED or (table[i, STATE] == LOST and table[i, LOST_S] <= report_lost_s):
            shown[count] = i
            count += 1
    ids, boxes = np.empty(count, np.int64), np.empty((count, 4))
    ages, states = np.empty(count, np.int64), np.empty(count, np.int8)
    for k in range(count):
        row = table[shown[k]]
        width, height = max(row[2], 1.0), max(row[3], 1.0)
        boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3] = row[0] - width / 2, row[1] - height / 2, width, height
        ids[k], ages[k], states[k] = np.int64(row[ID]), np.int64(row[AGE]), np.int8(row[STATE])
    return ids, boxes, ages, states, shown[:count]


@numba.njit(cache=True)
def correct_boxes(table: np.ndarray, track_rows: np.ndarray, boxes: np.ndarray, det_rows: np.ndarray, meas_std: float) -> None:
    """Kalman correction (step 5), in place, of the box filters of tracks ``track_rows`` with detections
    ``det_rows`` of ``boxes`` (M, 4) ``x, y, w, h`` px, measured with ``meas_std`` box heights of noise."""
    count = track_rows.shape[0]
    state, std = np.empty((count, 4)), np.empty(count)
    for k in range(count):
        x, y, w, h = boxes[det_rows[k], 0], boxes[det_rows[k], 1], boxes[det_rows[k], 2], boxes[det_rows[k], 3]
        state[k, 0], state[k, 1], state[k, 2], state[k, 3] = x + w / 2, y + h / 2, w, h
        std[k] = meas_std * h
    kalman.update(table[:, 0:11], track_rows, state, std)


@numba.njit(cache=True)
def new_track_rows(boxes: np.ndarray, confirmed: np.ndarray, first_id: int, meas_std: float,
                   init_velocity_std: float) -> np.ndarray:
    """(M, COLUMNS) table rows of new tracks at ``boxes`` (M, 4) ``x, y, w, h`` px (still, position variance
    ``(meas_std·h)²``, velocity variance ``(init_velocity_std·h)²``), ids from ``first_id``, CONFIRMED where
    ``confirmed`` (M,) else TENTATIVE, no ground filter (NaN) and no histogram."""
    m = boxes.shape[0]
    rows = np.zeros((m, COLUMNS))
    for k in range(m):
        x, y, w, h = boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3]
        rows[k, 0], rows[k, 1], rows[k, 2], rows[k, 3] = x + w / 2, y + h / 2, w, h
        position_std, velocity_std = meas_std * h, init_velocity_std * h
        rows[k, 8], rows[k, 10] = position_std * position_std, velocity_std * velocity_std
        for column in range(GROUND.start, GROUND.stop):
            rows[k, column] = np.nan
        rows[k, ID] = first_id + k
        rows[k, STATE] = CONFIRMED if confirmed[k] else TENTATIVE
        rows[k, APPEARANCE_S] = np.inf
    return rows


class FrameHistograms:
    """Colour histograms (:func:`~detta_studio.track.base.colour_histograms`) of one frame's detections ``boxes``
    (M, 4), each computed only when a compiled step first needs it (most frames need none or few): ``image``,
    ``red``, ``blue`` as :func:`~detta_studio.track.base.pixel_channels`, ``values`` (M, B) and ``known`` (M,)."""

    def __init__(self, rgb: np.ndarray, boxes: np.ndarray) -> None:
        self.image, self.red, self.blue = pixel_channels(rgb)
        self.boxes = boxes
        self.values = np.empty((len(boxes), HISTOGRAM.stop - HISTOGRAM.start))
        self.known = np.zeros(len(boxes), np.bool_)

    def arguments(self) -> tuple:
        return self.image, self.red, self.blue, self.boxes, self.values, self.known


@numba.njit(cache=True)
def _histogram(image: np.ndarray, red: int, blue: int, boxes: np.ndarray, values: np.ndarray, known: np.ndarray,
               detection: int) -> np.ndarray:
    """The histogram of detection ``detection`` (FrameHistograms' arrays), computed on first use."""
    if not known[detection]:
        values[detection] = colour_histograms_compiled(image, red, blue, boxes[detection : detection + 1])[0]
        known[detection] = True
    return values[detection]


@numba.njit(cache=True)
def _bhattacharyya(table_row: np.ndarray, histogram: np.ndarray) -> float:
    """Bhattacharyya distance between a track's histogram (columns HISTOGRAM of its row) and ``histogram``."""
    coefficient = 0.0
    for b in range(histogram.shape[0]):
        coefficient += np.sqrt(table_row[HISTOGRAM.start + b] * histogram[b])
    return np.sqrt(max(1.0 - coefficient, 0.0))


@numba.njit(cache=True)
def appearance_gate(table: np.ndarray, rows: np.ndarray, cols: np.ndarray, similarity: np.ndarray, image: np.ndarray,
                    red: int, blue: int, boxes: np.ndarray, values: np.ndarray, known: np.ndarray,
                    gate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The candidate pairs (rows, cols, similarity) without the competing ones (a track with several candidate
    detections or a detection with several candidate tracks) whose track has a histogram farther than ``gate``
    (Bhattacharyya distance) from the detection's."""
    per_track, per_detection = np.zeros(table.shape[0], np.int64), np.zeros(boxes.shape[0], np.int64)
    for k in range(rows.shape[0]):
        per_track[rows[k]] += 1
        per_detection[cols[k]] += 1
    keep = np.ones(rows.shape[0], np.bool_)
    for k in range(rows.shape[0]):
        competing = per_track[rows[k]] > 1 or per_detection[cols[k]] > 1
        if competing and np.isfinite(table[rows[k], APPEARANCE_S]):
            histogram = _histogram(image, red, blue, boxes, values, known, cols[k])
            keep[k] = _bhattacharyya(table[rows[k]], histogram) <= gate
    return rows[keep], cols[keep], similarity[keep]


@numba.njit(cache=True)
def reidentification_pairs(table: np.ndarray, matched_rows: np.ndarray, free: np.ndarray, image: np.ndarray, red: int,
                           blue: int, boxes: np.ndarray, values: np.ndarray, known: np.ndarray, gate_sigmas: float,
                           iou_gate: float, reid_gate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidate re-identifications (see :meth:`OnlineTracker._reidentify`): (K,) track rows, (K,) detection rows
    and similarity ``2 − distance`` of the unmatched non-tentative tracks with a histogram and the ``free`` (M,)
    detections within their buffered-IoU gate whose histograms are at most ``reid_gate`` apart."""
    matched = np.zeros(table.shape[0], np.bool_)
    for row in matched_rows:
        matched[row] = True
    tracks = np.flatnonzero(~matched & (table[:, STATE] != TENTATIVE) & np.isfinite(table[:, APPEARANCE_S]))
    detections = np.flatnonzero(free)
    if tracks.shape[0] == 0 or detections.shape[0] == 0:
        return tracks[:0], detections[:0], np.zeros(0)
    rows, cols, _ = gate_pairs_compiled(table[tracks, 0:11], boxes[detections], gate_sigmas, iou_gate)
    similarity = np.empty(rows.shape[0])
    kept = 0
    for k in range(rows.shape[0]):
        track, detection = tracks[rows[k]], detections[cols[k]]
        distance = _bhattacharyya(table[track], _histogram(image, red, blue, boxes, values, known, detection))
        if distance <= reid_gate:
            rows[kept], cols[kept], similarity[kept] = track, detection, 2.0 - distance
            kept += 1
    return rows[:kept], cols[:kept], similarity[:kept]


@numba.njit(cache=True)
def refresh_appearance(table: np.ndarray, track_rows: np.ndarray, det_rows: np.ndarray, image: np.ndarray, red: int,
                       blue: int, boxes: np.ndarray, values: np.ndarray, known: np.ndarray, refresh_s: float,
                       rate: float) -> None:
    """In place: matched tracks whose histogram is ``refresh_s`` old (or missing) blend in their detection's with
    weight ``rate`` (a missing one is replaced)."""
    for k in range(track_rows.shape[0]):
        row = table[track_rows[k]]
        if row[APPEARANCE_S] >= refresh_s:
            histogram = _histogram(image, red, blue, boxes, values, known, det_rows[k])
            weight = 1.0 if np.isinf(row[APPEARANCE_S]) else rate
            for b in range(histogram.shape[0]):
                row[HISTOGRAM.start + b] = (1.0 - weight) * row[HISTOGRAM.start + b] + weight * histogram[b]
            row[APPEARANCE_S] = 0.0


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
        self._strong_fits = np.zeros(FIT_MEMORY)  # ring of buffered IoUs (weak_fit_quantile)
        self._fits_written = 0
        self._frames_since_gate = 0
        self._weak_gate = self.config.low_iou_gate

    def __len__(self) -> int:
        return len(self._table)

    def update(self, detections: Detections, timestamp_ns: int, frame: Frame | None = None) -> Tracks:
        """Tracks one frame: ``detections`` at ``timestamp_ns``; ``frame`` (optional) gives the image (appearance)
        and camera geometry."""
        cfg = self.config
        dt = self._clock.step(timestamp_ns)
        boxes, scores = valid_detections(detections)
        ranks = self._ranks(scores)
        predict_table(self._table, dt, cfg.motion.accel_std, cfg.motion.ground_accel_std_mps2)
        histograms = FrameHistograms(frame.rgb, boxes) if frame is not None and frame.rgb is not None else None
        track_rows, det_rows = self._associate(boxes, ranks, histograms, dt)
        starts = ranks >= cfg.start_rank
        if histograms is not None:
            track_rows, det_rows = self._reidentify(starts, track_rows, det_rows, histograms)
        ground_xy = ground_positions(boxes, frame)
        self._correct(track_rows, det_rows, boxes, ranks[det_rows] >= cfg.confirmed_start_rank,
                      None if ground_xy is None else ground_xy[det_rows], histograms)
        starts[det_rows] = False
        tentative = np.flatnonzero(starts & (ranks < cfg.confirmed_start_rank))
        if len(tentative) and len(det_rows):
            overlap = iou_matrix(boxes[tentative], boxes[det_rows]).max(axis=1)
            starts[tentative[overlap >= cfg.tentative_overlap]] = False
        if starts.any():
            self._start(boxes[starts], ranks[starts] >= cfg.confirmed_start_rank, None if ground_xy is None else ground_xy[starts])
        return self._output(ground_xy is not None)

    def _associate(self, boxes: np.ndarray, ranks: np.ndarray, histograms: FrameHistograms | None, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Steps 3–4: matched (track rows, detection rows), ``dt`` seconds after the previous frame; tracks lost for
        longer than ``max_lost_s`` before this frame only take part in re-identification. With frames, competing
        pairs (a track with several candidate detections, a detection with several candidate tracks) whose colour
        histograms differ by more than ``appearance_gate`` are not allowed (:func:`appearance_gate`)."""
        cfg = self.config
        pairs = association_pairs(self._table, boxes, ranks, cfg.motion.gate_sigmas, cfg.weak_rank, cfg.min_rank,
                                  cfg.motion.iou_gate, self._weak_gate, cfg.motion.max_lost_s + dt)
        if histograms is not None and len(pairs[0]) > 1:
            pairs = appearance_gate(self._table, *pairs, *histograms.arguments(), cfg.appearance_gate)
        track_rows, det_rows = assign_pairs(*pairs, len(self._table), len(boxes))
        if cfg.weak_fit_quantile > 0:
            self._update_weak_gate(pairs, track_rows, det_rows, len(boxes))
        return track_rows, det_rows

    def _update_weak_gate(self, pairs: tuple[np.ndarray, np.ndarray, np.ndarray], track_rows: np.ndarray,
                          det_rows: np.ndarray, detections: int) -> None:
        """Remembers this frame's strong matches' buffered IoUs (:func:`remember_strong_fits`) and every
        :data:`FIT_REFRESH_FRAMES` frames sets the weak gate to ``max(low_iou_gate, their weak_fit_quantile
        quantile)``."""
        cfg = self.config
        bonus = min(len(self._table), detections) + 1.0  # as association_pairs adds it
        if len(track_rows):
            self._fits_written = remember_strong_fits(self._strong_fits, self._fits_written, self._table, *pairs,
                                                      track_rows, det_rows, bonus, detections)
        self._frames_since_gate += 1
        if self._frames_since_gate >= FIT_REFRESH_FRAMES and self._fits_written >= FIT_MIN_MATCHES:
            self._frames_since_gate = 0
            remembered = self._strong_fits[: min(self._fits_written, FIT_MEMORY)]
            self._weak_gate = max(cfg.low_iou_gate, quantile(remembered, cfg.weak_fit_quantile))

    def _reidentify(self, starts: np.ndarray, track_rows: np.ndarray, det_rows: np.ndarray,
                    histograms: FrameHistograms) -> tuple[np.ndarray, np.ndarray]:
        """Re-identification: unmatched detections that would start a track (``starts`` (M,) bool) are first
        offered to the unmatched lost or confirmed tracks that have a colour histogram, within the same buffered-IoU
        gate (wide after a long gap: it grows with the prediction's uncertainty) and at most ``reid_gate``
        Bhattacharyya distance apart; the closest in appearance win (optimal assignment). Returns the matched
        (track rows, detection rows) with the re-identified pairs appended."""
        cfg = self.config
        free = starts.copy()
        free[det_rows] = False
        rows, cols, similarity = reidentification_pairs(self._table, track_rows, free, *histograms.arguments(),
                                                        cfg.motion.gate_sigmas, cfg.motion.iou_gate, cfg.reid_gate)
        if not len(rows):
            return track_rows, det_rows
        rows, cols = assign_pairs(rows, cols, similarity, len(self._table), len(free))
        return np.concatenate([track_rows, rows]), np.concatenate([det_rows, cols])

    def _correct(self, track_rows: np.ndarray, det_rows: np.ndarray, boxes: np.ndarray, confirming: np.ndarray,
                 ground_xy: np.ndarray | None, histograms: FrameHistograms | None) -> None:
        """Step 5: Kalman correction of tracks ``track_rows`` with detections ``det_rows`` of ``boxes`` (and their
        ground positions ``ground_xy``), appearance refresh (:func:`refresh_appearance`), life cycles (``confirming``
        (M,): the detection confirms a tentative track at once), deletion."""
        cfg = self.config
        table = self._table
        correct_boxes(table, track_rows, boxes, det_rows, cfg.motion.meas_std)
        if ground_xy is not None:
            update_ground_filters(table[:, GROUND], track_rows, ground_xy, cfg.motion)  # a view: in place
        if histograms is not None:
            refresh_appearance(table, track_rows, det_rows, *histograms.arguments(), cfg.appearance_refresh_s, cfg.appearance_rate)
        alive = advance_life_cycle(table, track_rows, confirming, cfg.confirm_s, cfg.motion.max_lost_s, cfg.reid_s)
        if not alive.all():
            self._table = table[alive]

    def _start(self, boxes: np.ndarray, confirmed: np.ndarray, ground_xy: np.ndarray | None) -> None:
        """Step 6: new tracks for the unmatched detections ranked high enough (``confirmed`` (M,) bool: at birth)."""
        self._table = np.concatenate([self._table, self._new_rows(boxes, confirmed, ground_xy)])

    def _new_rows(self, boxes: np.ndarray, confirmed: np.ndarray, ground_xy: np.ndarray | None) -> np.ndarray:
        motion = self.config.motion
        rows = new_track_rows(boxes, confirmed, self._next_id, motion.meas_std, motion.init_velocity_std)
        if ground_xy is not None:
            rows[:, GROUND] = new_ground_filters(ground_xy, motion)
        self._next_id += len(boxes)
        return rows

    def _output(self, with_ground: bool) -> Tracks:
        ids, boxes, ages, states, shown = shown_tracks(self._table, self.config.motion.report_lost_s)
        ground_xy = ground_velocity = None
        if with_ground:
            rows = self._table[shown]
            ground_xy, ground_velocity = rows[:, GROUND.start : GROUND.start + 2], rows[:, GROUND.start + 2 : GROUND.start + 4]
        return Tracks(ids, boxes, ages, states, ground_xy, ground_velocity)
