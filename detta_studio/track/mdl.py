"""``mdl``: the paper's tracker — hypothesis generation and MDL model selection (Leibe et al. PAMI'08, as used by
Jafari et al. ICRA'14 and the DetTA pipeline).

Every frame, with arrays over all hypotheses H and all detections D of a sliding time window (which detections a
hypothesis holds is kept as a list of entries, :class:`Support`, never as an H × D matrix; IoU is computed only for
boxes that can overlap, :func:`detta_studio.geometry.iou_pairs`, ground distances only for close pairs, and the
H × H selection matrix stores only interacting pairs, so the cost grows about linearly with the crowd):

1. **Extend**: every hypothesis kept from the previous frame predicts its box with a constant-velocity Kalman filter
   (image plane, ``cx, cy, w, h`` px) and takes the detection that fits it best (optimal assignment on the buffered
   IoU with the prediction — both boxes grown by the prediction's uncertainty,
   :func:`~detta_studio.track.base.gate_pairs` — gate ``iou_gate``); unmatched ones continue on their prediction.
2. **Grow**: from every current detection whose score rank (:class:`~detta_studio.track.base.ScoreRanks`, in
   [0, 1], unchanged by any monotone remap of the scores) is >= ``seed_rank`` a new hypothesis is grown *backwards in
   time*: a Kalman filter started at the detection runs over the window's earlier frames (newest first) and at each
   takes the detection that best fits its prediction (no exclusivity: the set is overcomplete). A grown
   hypothesis whose detections are exactly those of an extended one is dropped as a duplicate.
3. **Score**: hypothesis i's merit ``Q_ii = Σ_d w_d·((1 − ε₂) + ε₂·s_d·f_id·a_id) − ε₁`` over its detections d, with
   ``w_d = exp(−age_d / decay_s)`` (older evidence counts less), ``s_d`` the detection's score rank, ``f_id`` the motion
   agreement (IoU of the detection with the hypothesis' prediction) and ``a_id`` the appearance agreement
   (Bhattacharyya coefficient between the detection's colour histogram and the hypothesis' running histogram; 1
   without a frame). Interactions ``Q_ij = −½·(shared evidence) − ½·ε₃·o_ij`` penalise detections claimed by both
   and physical overlap ``o_ij``: with camera geometry, ``exp(−d²/(2·(overlap_distance_m/2)²))`` for two hypotheses
   closer than ``overlap_distance_m`` on the ground (people occluding each other in the image are not in each
   other's way); without it, the IoU of the current boxes where above ``overlap_iou``.
4. **Select** the subset maximising ``mᵀ Q m`` (:func:`detta_studio.track.selection.select`: exact per small
   connected component, greedy with a bound above ``exact_limit``).
5. **Identity**: an extended hypothesis keeps its id; a selected grown hypothesis takes over the id of the
   previously selected hypothesis it shares most detections with (at least ``inherit_min_shared``), if that one
   was not selected, else gets a new id. Selected hypotheses are the next frame's set.

Output: selected hypotheses with at least ``min_hits`` detections, CONFIRMED when they have a detection in this
frame, LOST (predicted box) for ``report_lost_s`` seconds after their last one; deleted after ``max_lost_s``.
Every hypothesis also has a constant-velocity Kalman filter on the ground plane (metres) when the frames have
intrinsics and a ground plane, fed with its detections' foot points; tracks then carry its position and velocity.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from detta_studio.geometry import iou_pairs, iou_rows
from detta_studio.track import kalman
from detta_studio.track.base import (
    Clock,
    MotionConfig,
    ScoreRanks,
    assign,
    assign_pairs,
    boxes_to_state,
    colour_histograms,
    gate_pairs,
    ground_positions,
    new_ground_filters,
    state_to_boxes,
    update_ground_filters,
    valid_detections,
)
from detta_studio.track.selection import select
from detta_studio.types import Detections, Frame, Tracks, TrackState

@dataclass(frozen=True)
class MdlConfig:
    """Parameters of the ``mdl`` tracker: score thresholds are ranks in [0, 1] (the fraction of the detector's
    recent scores at or below a score, :class:`~detta_studio.track.base.ScoreRanks`), times are seconds; the same
    defaults for every detector and frame rate (see BENCHMARKS.md, "Tracking robustness")."""

    motion: MotionConfig = field(default_factory=MotionConfig)
    """Motion model, gates and life cycle (shared with ``online``)."""
    min_rank: float = 0.0
    """Detections ranked below this are not used at all."""
    seed_rank: float = 0.65
    """Detections ranked at or above this seed new hypotheses."""
    window_s: float = 2.0
    """Length of the detection window hypotheses are grown back over and scored on."""
    max_window_frames: int = 15
    """At most this many past frames are searched when growing a hypothesis."""
    decay_s: float = 1.0
    """Time constant of the evidence weight exp(−age/decay_s)."""
    model_cost: float = 1.0
    """ε₁: the cost of one more hypothesis in the explanation (MDL model cost)."""
    evidence_weight: float = 0.5
    """ε₂: share of a detection's evidence that depends on its score rank, motion and appearance agreement."""
    overlap_cost: float = 2.0
    """ε₃: weight of the physical-overlap interaction."""
    overlap_iou: float = 0.5
    """Without camera geometry: current boxes overlapping more than this interact."""
    overlap_distance_m: float = 0.5
    """With camera geometry: hypotheses closer than this on the ground interact."""
    inherit_min_shared: int = 2
    """A grown hypothesis needs this many shared detections to take over an older hypothesis' id."""
    min_hits: int = 2
    """Hypotheses with fewer detections are tracked but not reported."""
    appearance_rate: float = 0.2
    """Weight of a new detection in a hypothesis' running colour histogram."""
    exact_limit: int = 12
    """Connected components of the selection problem up to this size are solved exactly."""


def ground_motion(boxes: np.ndarray, velocity_px: np.ndarray, frame: Frame | None) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Ground position (N, 2) m and velocity (N, 2) m/s of boxes moving at ``velocity_px`` (N, 4) of
    ``cx, cy, w, h`` px/s: the foot points now and 0.1 s later mapped to the ground. (None, None) without geometry."""
    now = ground_positions(boxes, frame)
    if now is None:
        return None, None
    step = 0.1
    later = ground_positions(state_to_boxes(boxes_to_state(boxes) + step * velocity_px), frame)
    return now, (later - now) / step


@dataclass(frozen=True)
class Support:
    """Which detections of the window each hypothesis holds, and how well each fits its motion: one entry per
    (hypothesis, detection) pair, ``rows`` (K,) hypothesis, ``cols`` (K,) window column, ``fit`` (K,) in (0, 1].
    A hypothesis holds at most one detection per frame, so K stays about H × frames in the window, whatever the
    number of detections: the (H, D) matrix is never built."""

    rows: np.ndarray
    cols: np.ndarray
    fit: np.ndarray
    shape: tuple[int, int]

    @classmethod
    def empty(cls, hypotheses: int = 0, columns: int = 0) -> Support:
        """No entries: ``hypotheses`` hypotheses holding none of ``columns`` detections."""
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), (hypotheses, columns))

    def counts(self) -> np.ndarray:
        """(H,) number of detections held by each hypothesis."""
        return np.bincount(self.rows, minlength=self.shape[0])

    def members(self, values: np.ndarray | None = None) -> sparse.csr_matrix:
        """The (H, D) matrix holding ``values`` (K,) (default 1) at the entries, for products."""
        data = np.ones(len(self.rows)) if values is None else values
        return sparse.csr_matrix((data, (self.rows, self.cols)), shape=self.shape)

    def columns_from(self, start: int) -> Support:
        """Without the window's first ``start`` columns."""
        keep = self.cols >= start
        return Support(self.rows[keep], self.cols[keep] - start, self.fit[keep], (self.shape[0], self.shape[1] - start))

    def beside(self, other: Support) -> Support:
        """Columns of ``other`` appended after these (same hypotheses)."""
        return Support(np.concatenate([self.rows, other.rows]), np.concatenate([self.cols, other.cols + self.shape[1]]),
                       np.concatenate([self.fit, other.fit]), (self.shape[0], self.shape[1] + other.shape[1]))

    def above(self, other: Support) -> Support:
        """Hypotheses of ``other`` appended after these (same columns)."""
        return Support(np.concatenate([self.rows, other.rows + self.shape[0]]), np.concatenate([self.cols, other.cols]),
                       np.concatenate([self.fit, other.fit]), (self.shape[0] + other.shape[0], self.shape[1]))

    def take(self, hypotheses: np.ndarray) -> Support:
        """Only the given (distinct) hypotheses, renumbered in the given order."""
        new_row = np.full(self.shape[0], -1, np.int64)
        new_row[hypotheses] = np.arange(len(hypotheses))
        keep = new_row[self.rows] >= 0
        return Support(new_row[self.rows[keep]], self.cols[keep], self.fit[keep], (len(hypotheses), self.shape[1]))

    def row_minimum(self, values: np.ndarray, initial: int) -> np.ndarray:
        """(H,) the minimum of ``values`` (D,) over each hypothesis' columns and ``initial``."""
        result = np.full(self.shape[0], initial, dtype=np.asarray(values).dtype)
        np.minimum.at(result, self.rows, values[self.cols])
        return result


class MdlTracker:
    """The ``mdl`` tracker (see the module docstring). Ids start at 1 and belong to this instance."""

    name = "mdl"

    def __init__(self, config: MdlConfig | None = None) -> None:
        self.config = config or MdlConfig()
        self.reset()

    def reset(self) -> None:
        """Forgets all hypotheses, the detection window, the clock, the score memory and the id counter."""
        self._clock = Clock()
        self._ranks = ScoreRanks()
        self._frame_count = 0
        self._next_id = 1
        # Detection window: one column per detection of the last window_s seconds.
        self._window_boxes = np.zeros((0, 4))
        self._window_ranks = np.zeros(0)
        self._window_time_ns = np.zeros(0, np.int64)
        self._window_frame = np.zeros(0, np.int64)
        self._window_hist: np.ndarray | None = None
        # Hypotheses: one row each.
        self._filters = np.zeros((0, 11))  # box filters (kalman row layout): cx, cy, w, h (px), rates (px/s), covariance
        self._ground = np.zeros((0, 7))  # ground filters (kalman row layout, m): x, y, vx, vy, covariance; NaN = none yet
        self._support = Support.empty()  # detections held by each hypothesis, with their motion fit
        self._ids = np.zeros(0, np.int64)
        self._hits = np.zeros(0, np.int64)
        self._age = np.zeros(0, np.int64)
        self._lost_s = np.zeros(0)
        self._appearance: np.ndarray | None = None  # (H, B) running histograms

    def __len__(self) -> int:
        return len(self._ids)

    # -- one frame ----------------------------------------------------------------------------------------------
    def update(self, detections: Detections, timestamp_ns: int, frame: Frame | None = None) -> Tracks:
        """Tracks one frame: ``detections`` at ``timestamp_ns``; ``frame`` (optional) gives pixels and geometry."""
        cfg = self.config
        motion = cfg.motion
        dt = self._clock.step(timestamp_ns)
        boxes, scores = valid_detections(detections)
        ranks = self._ranks(scores)
        keep = ranks >= cfg.min_rank
        boxes, ranks = boxes[keep], ranks[keep]
        histograms = colour_histograms(frame.rgb if frame is not None else None, boxes)
        self._drop_old_window(int(timestamp_ns))
        if histograms is None:
            self._appearance = self._window_hist = None
        elif self._appearance is None:  # the first frame with pixels: kept hypotheses start from a uniform model
            self._appearance = np.full((len(self), histograms.shape[1]), 1.0 / histograms.shape[1])
        self._frame_count += 1

        # 1. Extend the kept hypotheses.
        if dt > 0 and len(self):
            kalman.predict(self._filters, dt, motion.accel_std * np.maximum(self._filters[:, 3], 1.0))
            kalman.predict(self._ground, dt, np.full(len(self), motion.ground_accel_std_mps2))
            self._lost_s = self._lost_s + dt
            self._age = self._age + 1
        predicted = state_to_boxes(self._filters[:, :4])
        rows, cols = assign_pairs(*gate_pairs(self._filters, boxes, motion.gate_sigmas, motion.iou_gate), len(self), len(boxes))
        current_fit = Support(rows, cols, np.maximum(iou_rows(predicted[rows], boxes[cols]), 1e-3), (len(self), len(boxes)))
        kalman.update(self._filters, rows, boxes_to_state(boxes[cols]), motion.meas_std * boxes[cols, 3])
        self._hits[rows] += 1
        self._lost_s[rows] = 0.0
        ground_xy = ground_positions(boxes, frame)
        if ground_xy is not None:
            update_ground_filters(self._ground, rows, ground_xy[cols], motion)
        if histograms is not None:
            self._appearance[rows] = (1 - cfg.appearance_rate) * self._appearance[rows] + cfg.appearance_rate * histograms[cols]
        first_new_column = len(self._window_ranks)
        self._append_window(boxes, ranks, int(timestamp_ns), histograms)
        extended_support = self._support.beside(current_fit)
        extended_count = len(self)

        # 2. Grow new hypotheses backwards from the current detections.
        seeds = np.flatnonzero(ranks >= cfg.seed_rank)
        grown_support, grown_velocity = self._grow(boxes[seeds], first_new_column + seeds)
        fresh = np.flatnonzero(~_duplicates(grown_support, extended_support))
        seeds, grown_support, grown_velocity = seeds[fresh], grown_support.take(fresh), grown_velocity[fresh]

        support = extended_support.above(grown_support)
        filters = np.concatenate([self._filters, kalman.initial_rows(
            boxes_to_state(boxes[seeds]), motion.meas_std * boxes[seeds, 3], motion.init_velocity_std * boxes[seeds, 3], grown_velocity)])
        ground = np.concatenate([self._ground, self._new_ground_rows(boxes[seeds], grown_velocity, frame)])
        ids = np.concatenate([self._ids, np.zeros(len(seeds), np.int64)])
        hits = np.concatenate([self._hits, grown_support.counts()])
        first_frame = grown_support.row_minimum(self._window_frame, self._frame_count)
        age = np.concatenate([self._age, self._frame_count - first_frame])
        lost_s = np.concatenate([self._lost_s, np.zeros(len(seeds))])
        appearance = None if histograms is None else np.concatenate([self._appearance, histograms[seeds]])

        # 3.–4. Score and select.
        overlap = self._physical_overlap(state_to_boxes(filters[:, :4]), ground[:, :2] if ground_xy is not None else None)
        Q = self._selection_matrix(support, appearance, overlap, int(timestamp_ns))
        chosen = select(Q, cfg.exact_limit).chosen & (lost_s <= motion.max_lost_s)

        # 5. Identity.
        ids = self._assign_ids(ids, chosen, support, extended_count)

        self._filters, self._ground = filters[chosen], ground[chosen]
        self._support = support.take(np.flatnonzero(chosen))
        self._ids, self._hits, self._age, self._lost_s = ids[chosen], hits[chosen], age[chosen], lost_s[chosen]
        self._appearance = appearance[chosen] if appearance is not None else None
        return self._output(frame)

    # -- steps --------------------------------------------------------------------------------------------------
    def _drop_old_window(self, timestamp_ns: int) -> None:
        """Drops the detections older than ``window_s`` (the window is in time order: they are its first columns)."""
        start = int(np.searchsorted(self._window_time_ns, timestamp_ns - int(self.config.window_s * 1e9)))
        if start == 0:
            return
        self._window_boxes, self._window_ranks = self._window_boxes[start:], self._window_ranks[start:]
        self._window_time_ns, self._window_frame = self._window_time_ns[start:], self._window_frame[start:]
        if self._window_hist is not None:
            self._window_hist = self._window_hist[start:]
        self._support = self._support.columns_from(start)

    def _append_window(self, boxes: np.ndarray, ranks: np.ndarray, timestamp_ns: int, histograms: np.ndarray | None) -> None:
        self._window_boxes = np.concatenate([self._window_boxes, boxes])
        self._window_ranks = np.concatenate([self._window_ranks, ranks])
        self._window_time_ns = np.concatenate([self._window_time_ns, np.full(len(boxes), timestamp_ns, np.int64)])
        self._window_frame = np.concatenate([self._window_frame, np.full(len(boxes), self._frame_count, np.int64)])
        if histograms is not None:
            previous = self._window_hist if self._window_hist is not None and len(self._window_hist) == len(self._window_ranks) - len(boxes) else None
            if previous is None:
                previous = np.full((len(self._window_ranks) - len(boxes), histograms.shape[1]), 1.0 / histograms.shape[1])
            self._window_hist = np.concatenate([previous, histograms])

    def _grow(self, seed_boxes: np.ndarray, seed_columns: np.ndarray) -> tuple[Support, np.ndarray]:
        """Grows one hypothesis per seed backwards through the window. Returns their support (S hypotheses) and
        forward velocity (S, 4) px/s."""
        cfg = self.config
        motion = cfg.motion
        count = len(seed_boxes)
        member_rows, member_columns, member_fit = [np.arange(count)], [np.asarray(seed_columns)], [np.ones(count)]
        if count == 0:
            return Support.empty(0, len(self._window_ranks)), np.zeros((0, 4))
        backwards = kalman.initial_rows(boxes_to_state(seed_boxes), motion.meas_std * seed_boxes[:, 3],
                                        motion.init_velocity_std * seed_boxes[:, 3])
        lost = np.zeros(count)
        current_frame = self._frame_count
        past_frames = np.unique(self._window_frame[self._window_frame < current_frame])[::-1][: cfg.max_window_frames]
        previous_ns = int(self._window_time_ns[seed_columns[0]])
        for past in past_frames:
            columns = np.flatnonzero(self._window_frame == past)
            time_ns = int(self._window_time_ns[columns[0]])
            step = (previous_ns - time_ns) / 1e9  # positive: time runs backwards for this filter
            previous_ns = time_ns
            kalman.predict(backwards, step, motion.accel_std * np.maximum(backwards[:, 3], 1.0))
            lost += step
            alive = lost <= motion.max_lost_s
            predicted = state_to_boxes(backwards[:, :4])
            rows, cols, fit = gate_pairs(backwards, self._window_boxes[columns], motion.gate_sigmas, motion.iou_gate)
            best = np.lexsort((-fit, rows))  # per seed, the best fit first (stable: the leftmost column on ties)
            rows, cols = rows[best], cols[best]
            first = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]]) if len(rows) else np.zeros(0, np.int64)
            rows, chosen_columns = rows[first], columns[cols[first]]
            rows, chosen_columns = rows[alive[rows]], chosen_columns[alive[rows]]
            member_rows.append(rows)
            member_columns.append(chosen_columns)
            member_fit.append(np.maximum(iou_rows(predicted[rows], self._window_boxes[chosen_columns]), 1e-3))
            kalman.update(backwards, rows, boxes_to_state(self._window_boxes[chosen_columns]), motion.meas_std * self._window_boxes[chosen_columns, 3])
            lost[rows] = 0.0
        support = Support(np.concatenate(member_rows), np.concatenate(member_columns), np.concatenate(member_fit),
                          (count, len(self._window_ranks)))
        return support, -backwards[:, 4:8]

    def _new_ground_rows(self, boxes: np.ndarray, velocity_px: np.ndarray, frame: Frame | None) -> np.ndarray:
        """Ground filters of grown hypotheses: at the seed's foot point, moving as its image velocity implies
        (NaN rows without geometry)."""
        position, velocity = ground_motion(boxes, velocity_px, frame)
        if position is None:
            return np.full((len(boxes), 7), np.nan)
        return new_ground_filters(position, self.config.motion, velocity)

    def _physical_overlap(self, boxes: np.ndarray, ground_xy: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The physical overlap o_ij of the module docstring as (K,) ``rows``, ``cols``, ``values`` over the
        interacting pairs i ≠ j only (both orders): never an (H, H) matrix."""
        cfg = self.config
        if ground_xy is not None:
            placed = np.flatnonzero(np.isfinite(ground_xy).all(axis=1))
            pairs = cKDTree(ground_xy[placed]).query_pairs(cfg.overlap_distance_m, output_type="ndarray")
            first, second = placed[pairs[:, 0]], placed[pairs[:, 1]]
            distance = np.linalg.norm(ground_xy[first] - ground_xy[second], axis=1)
            close = distance < cfg.overlap_distance_m
            first, second, distance = first[close], second[close], distance[close]
            values = np.exp(-(distance**2) / (2 * (cfg.overlap_distance_m / 2) ** 2))
            return np.concatenate([first, second]), np.concatenate([second, first]), np.concatenate([values, values])
        rows, cols, iou = iou_pairs(boxes, boxes, cfg.overlap_iou)
        above = (iou > cfg.overlap_iou) & (rows != cols)
        return rows[above], cols[above], iou[above]

    def _selection_matrix(self, support: Support, appearance: np.ndarray | None,
                          overlap: tuple[np.ndarray, np.ndarray, np.ndarray], timestamp_ns: int) -> sparse.csr_matrix:
        """The (H, H) matrix Q of the module docstring, sparse (only interacting pairs are stored); evidence is
        computed only where a hypothesis holds a detection. ``overlap``: :meth:`_physical_overlap`'s pairs."""
        cfg = self.config
        hypothesis, detection = support.rows, support.cols
        weight = np.exp(-(timestamp_ns - self._window_time_ns[detection]) / 1e9 / cfg.decay_s)
        agreement = support.fit * self._window_ranks[detection]
        if appearance is not None and self._window_hist is not None:
            agreement = agreement * np.einsum("kb,kb->k", np.sqrt(appearance)[hypothesis], np.sqrt(self._window_hist)[detection])
        evidence = weight * ((1 - cfg.evidence_weight) + cfg.evidence_weight * agreement)
        # [i, j]: evidence of i's detections that j also claims.
        claimed = support.members(evidence) @ support.members().T
        shared = (0.5 * (claimed + claimed.T)).tocoo()
        between = shared.row != shared.col
        overlap_rows, overlap_cols, overlap_values = overlap
        hypotheses = support.shape[0]
        diagonal = np.arange(hypotheses)
        rows = np.concatenate([shared.row[between], overlap_rows, diagonal])
        cols = np.concatenate([shared.col[between], overlap_cols, diagonal])
        values = np.concatenate([-0.5 * shared.data[between], -(0.5 * cfg.overlap_cost) * overlap_values,
                                 np.bincount(hypothesis, evidence, minlength=hypotheses) - cfg.model_cost])
        Q = sparse.csr_matrix((values, (rows, cols)), shape=(hypotheses, hypotheses))
        Q.eliminate_zeros()
        return Q

    def _assign_ids(self, ids: np.ndarray, chosen: np.ndarray, support: Support, extended_count: int) -> np.ndarray:
        """Ids of the chosen hypotheses: kept, inherited from an unchosen older hypothesis, or new."""
        cfg = self.config
        ids = ids.copy()
        new_rows = np.flatnonzero(chosen & (np.arange(len(ids)) >= extended_count))
        orphans = np.flatnonzero(~chosen[:extended_count] & (ids[:extended_count] > 0))
        if len(new_rows) and len(orphans):
            members = support.members()
            shared = (members[new_rows] @ members[orphans].T).toarray()
            rows, cols = assign(shared, float(cfg.inherit_min_shared))
            ids[new_rows[rows]] = ids[orphans[cols]]
        unnamed = new_rows[ids[new_rows] == 0]
        ids[unnamed] = np.arange(self._next_id, self._next_id + len(unnamed))
        self._next_id += len(unnamed)
        return ids

    def _output(self, frame: Frame | None) -> Tracks:
        cfg = self.config
        seen = self._lost_s == 0
        shown = (self._hits >= cfg.min_hits) & (seen | (self._lost_s <= cfg.motion.report_lost_s))
        boxes = state_to_boxes(self._filters[shown, :4])
        state = np.where(seen[shown], TrackState.CONFIRMED, TrackState.LOST).astype(np.int8)
        ground_xy = ground_velocity = None
        if frame is not None and frame.intrinsics is not None and frame.ground_plane is not None:
            ground_xy, ground_velocity = self._ground[shown, 0:2], self._ground[shown, 2:4]
        return Tracks(self._ids[shown], boxes, self._age[shown], state, ground_xy, ground_velocity)


def _duplicates(grown: Support, existing: Support) -> np.ndarray:
    """(S,) bool: grown hypotheses whose detections are exactly those of an existing hypothesis."""
    shared = (grown.members() @ existing.members().T).tocoo()
    same = (shared.data == grown.counts()[shared.row]) & (shared.data == existing.counts()[shared.col])
    duplicate = np.zeros(grown.shape[0], bool)
    duplicate[shared.row[same]] = True
    return duplicate
