"""What every tracker shares: cleaning detections, the clock (Δt from timestamps), score ranks, the motion model
and life-cycle parameters (:class:`MotionConfig`), gating, ground-plane positions and filters.

Score-scale invariance: trackers never compare a detection score with a fixed number. :class:`ScoreRanks` turns
each score into its rank in the detector's recent score distribution (the fraction of recent scores at or below
it), and thresholds are ranks: any strictly increasing remap of a detector's scores (s², √s, 0.5·s, a calibration)
leaves every rank, and so every track, exactly as it was.

Bad input handling, the same for all trackers (tested in ``tests/track/test_tracker_bad_input.py``):

* detection rows whose box or score is not finite, or whose width or height is <= 0, are dropped before tracking;
* an empty :class:`Detections` is a frame without detections (tracks are predicted, missed, and may be lost);
* a timestamp equal to the previous one (duplicated frame time) gives Δt = 0: no prediction, association and
  correction run on the current state;
* a timestamp earlier than the previous one raises :class:`DettaError` naming both (call ``reset()`` when a clock
  really jumps back, e.g. between recordings).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from detta_studio.errors import DettaError
from detta_studio.geometry import foot_points, pixels_to_ground
from detta_studio.track import kalman
from detta_studio.types import Detections, Frame

SCORE_MEMORY = 2000
"""Number of most recent detection scores :class:`ScoreRanks` ranks against (a few seconds to minutes of video)."""
RANK_REFRESH = 0.05
""":class:`ScoreRanks` re-sorts its memory when this share of it arrived since the last sort."""
HISTOGRAM_BINS = (8, 4)
"""Hue × saturation bins of the appearance histograms (:func:`colour_histograms`)."""
HISTOGRAM_SAMPLES = 256
"""About this many pixels of a region, on a regular grid, make its histogram (8 per bin on average)."""


@dataclass(frozen=True)
class MotionConfig:
    """Motion model, gating and track life cycle, the same for every tracker (times in seconds, sizes in box
    heights, so nothing depends on the frame rate or on the person's size in the image)."""

    accel_std: float = 1.0
    """Process noise of the box filter: acceleration standard deviation, box heights per s²."""
    meas_std: float = 0.05
    """Measurement noise: standard deviation of a detected box's centre and size, box heights."""
    init_velocity_std: float = 2.0
    """Velocity uncertainty of a new track, box heights per s."""
    iou_gate: float = 0.3
    """Minimum buffered IoU (:func:`gate_pairs`) between a detection and a track's predicted box."""
    gate_sigmas: float = 1.0
    """The buffer of :func:`gate_pairs`: this many predicted position standard deviations on every side, so the
    gate widens with Δt (lower frame rates, lost tracks) and with the box's size, never a number of pixels."""
    max_lost_s: float = 1.0
    """A track without a detection for longer than this is deleted."""
    report_lost_s: float = 0.0
    """Seconds after its last detection during which a track is reported with its predicted box (LOST)."""
    ground_accel_std_mps2: float = 2.0
    """Process noise of the ground-plane filter, m/s²."""
    ground_meas_std_m: float = 0.3
    """Measurement noise of a foot point projected to the ground, m."""
    ground_init_velocity_std_mps: float = 2.0
    """Velocity uncertainty of a new ground-plane filter, m/s."""


class ScoreRanks:
    """Detection scores → ranks in [0, 1]: the fraction of the detector's remembered scores (up to the last
    :data:`SCORE_MEMORY`) at or below each score. Ranks, not scores, are what trackers threshold, so any strictly
    increasing remap of the scores changes no rank. Equal scores share a rank (a detector with one constant score
    gives every detection rank 1).

    The sorted reference is refreshed whenever the scores that arrived since the last refresh make up more than
    :data:`RANK_REFRESH` of the memory (so at every frame while the memory is small, about every 20th frame once it
    is full): one sort per refresh instead of an insertion per detection.
    """

    def __init__(self, memory: int = SCORE_MEMORY) -> None:
        self.memory = memory
        self.reset()

    def reset(self) -> None:
        self._ring = np.zeros(self.memory)  # remembered scores, circular
        self._reference = np.zeros(0)  # the remembered scores at the last refresh, sorted
        self._state = np.zeros(2, np.int64)  # scores seen so far, scores seen since the last refresh

    def __call__(self, scores: np.ndarray) -> np.ndarray:
        """(M,) ranks of ``scores`` (M,), after adding them to the memory."""
        scores = np.asarray(scores, dtype=np.float64)
        remembered = _remember(self._ring, self._state, scores, RANK_REFRESH)
        if remembered:  # re-sort (numpy's sort: numba's is several times slower)
            self._reference = np.sort(self._ring[:remembered])
        return _ranks(self._reference, scores)


@numba.njit(cache=True)
def _remember(ring: np.ndarray, state: np.ndarray, scores: np.ndarray, refresh: float) -> int:
    """Writes ``scores`` into the circular ``ring``; returns the number of remembered scores when the sorted
    reference is due for a refresh, else 0. ``state``: (scores seen so far, scores seen since the last refresh)."""
    memory = ring.shape[0]
    for score in scores:
        ring[state[0] % memory] = score
        state[0] += 1
    state[1] += scores.shape[0]
    remembered = min(state[0], memory)
    if scores.shape[0] and (state[1] > refresh * remembered or state[1] == state[0]):
        state[1] = 0
        return remembered
    return 0


@numba.njit(cache=True)
def _ranks(reference: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """(M,) the fraction of the sorted ``reference`` at or below each of ``scores`` (M,)."""
    ranks = np.empty(scores.shape[0])
    for k in range(scores.shape[0]):
        ranks[k] = np.searchsorted(reference, scores[k], side="right") / reference.shape[0]
    return ranks


def valid_detections(detections: Detections) -> tuple[np.ndarray, np.ndarray]:
    """(boxes (M, 4) px, scores (M,)) of the rows with a finite box and score and positive width and height."""
    boxes, scores = detections.boxes, detections.scores
    keep = _valid_rows(boxes, scores)
    if keep is None:
        return boxes, scores
    return boxes[keep], scores[keep]


@numba.njit(cache=True)
def _valid_rows(boxes: np.ndarray, scores: np.ndarray) -> np.ndarray | None:
    """None when every row of :func:`valid_detections` is valid, else the (M,) bool mask of the valid ones."""
    keep = np.ones(scores.shape[0], np.bool_)
    every = True
    for k in range(scores.shape[0]):
        x, y, w, h = boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3]
        keep[k] = np.isfinite(x + y + w + h + scores[k]) and w > 0 and h > 0
        every = every and keep[k]
    return None if every else keep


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


def colour_histograms(rgb: np.ndarray | None, boxes: np.ndarray) -> np.ndarray | None:
    """(M, B) normalised hue-saturation histograms (B = 8 hue × 4 saturation bins, :data:`HISTOGRAM_BINS`; hue
    over 0–360°, saturation (max − min)/max over 0–1) of the torso region of each box (the middle half in width,
    20–60 % of the height, clipped to the image) of the (H, W, 3) uint8 ``rgb`` image, or None without an image.
    Rows sum to 1 (uniform when the region is empty). One compiled pass over a grid of about
    :data:`HISTOGRAM_SAMPLES` pixels of each region, so the cost does not grow with the image or box size."""
    if rgb is None:
        return None
    return colour_histograms_compiled(*pixel_channels(rgb), np.asarray(boxes, dtype=np.float64))


def pixel_channels(rgb: np.ndarray) -> tuple[np.ndarray, int, int]:
    """(image, red channel, blue channel) to read ``rgb`` (H, W, 3) from without a copy: a channel-reversed view of
    a BGR image (as decoded) is read as the BGR image it views."""
    return (rgb[:, :, ::-1], 2, 0) if rgb.strides[2] < 0 else (rgb, 0, 2)


def _hue_saturation_bins() -> np.ndarray:
    """(32768,) uint8: the histogram bin (hue bin × saturation bins + saturation bin) of every colour quantised to
    5 bits per channel (index ``r >> 3 << 10 | g >> 3 << 5 | b >> 3``), from the cell's centre colour: hue over
    0–360° in ``HISTOGRAM_BINS[0]`` bins, saturation (max − min)/max over 0–1 in ``HISTOGRAM_BINS[1]``."""
    hue_bins, saturation_bins = HISTOGRAM_BINS
    levels = np.arange(32) * 8.0 + 4.0
    r, g, b = (channel.ravel() for channel in np.meshgrid(levels, levels, levels, indexing="ij"))
    high, low = np.maximum(np.maximum(r, g), b), np.minimum(np.minimum(r, g), b)
    spread = high - low
    safe = np.where(spread > 0, spread, 1.0)
    hue = np.where(high == r, 60.0 * (g - b) / safe, np.where(high == g, 120.0 + 60.0 * (b - r) / safe, 240.0 + 60.0 * (r - g) / safe))
    hue = np.where(spread > 0, np.mod(hue, 360.0), 0.0)
    hue_bin = np.minimum((hue * hue_bins / 360.0).astype(int), hue_bins - 1)
    saturation_bin = np.minimum((spread / high * saturation_bins).astype(int), saturation_bins - 1)
    return (hue_bin * saturation_bins + saturation_bin).astype(np.uint8)


HUE_SATURATION_BINS = _hue_saturation_bins()
"""The bin of every 5-bit-per-channel colour (:func:`_hue_saturation_bins`)."""


@numba.njit(cache=True)
def colour_histograms_compiled(image: np.ndarray, red: int, blue: int, boxes: np.ndarray) -> np.ndarray:
    """:func:`colour_histograms` of ``boxes`` (M, 4) ``x, y, w, h`` px in ``image`` (H, W, 3) uint8 whose channels
    ``red``, 1, ``blue`` are R, G, B (:func:`pixel_channels`), callable from other compiled kernels: every step-th
    pixel of a region in both directions, the step chosen for about :data:`HISTOGRAM_SAMPLES` pixels, binned through
    :data:`HUE_SATURATION_BINS`."""
    lookup = HUE_SATURATION_BINS
    bins = HISTOGRAM_BINS[0] * HISTOGRAM_BINS[1]
    height, width = image.shape[0], image.shape[1]
    result = np.zeros((boxes.shape[0], bins))
    for k in range(boxes.shape[0]):
        x, y, w, h = boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3]
        x0, x1 = min(max(int(x + 0.25 * w), 0), width), min(max(int(x + 0.75 * w), 0), width)
        y0, y1 = min(max(int(y + 0.2 * h), 0), height), min(max(int(y + 0.6 * h), 0), height)
        step = max(1, int(np.sqrt(max(x1 - x0, 0) * max(y1 - y0, 0) / HISTOGRAM_SAMPLES)))
        count = 0
        for row in range(y0, y1, step):
            for column in range(x0, x1, step):
                colour = (np.int64(image[row, column, red]) >> 3 << 10) | (np.int64(image[row, column, 1]) >> 3 << 5) | (np.int64(image[row, column, blue]) >> 3)
                result[k, lookup[colour]] += 1.0
                count += 1
        if count:
            result[k] /= count
        else:
            result[k] = 1.0 / bins
    return result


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
    """Optimal assignment of rows to columns of an (N, M) similarity matrix: the matching that maximises the
    summed similarity over pairs with similarity >= ``minimum`` (> 0); other pairs are never matched.

    Returns (rows, cols) int arrays of the matched pairs. See :func:`assign_pairs`.
    """
    rows, cols = np.nonzero(similarity >= minimum)
    return assign_pairs(rows.astype(np.int64), cols.astype(np.int64), similarity[rows, cols].astype(np.float64), *similarity.shape)


@numba.njit(cache=True)
def _bipartite_components(rows: np.ndarray, cols: np.ndarray, n: int, m: int) -> np.ndarray:
    """Component label of every candidate pair of the bipartite graph (union-find over the N + M nodes)."""
    parent = np.arange(n + m)
    for k in range(rows.shape[0]):
        a, b = rows[k], n + cols[k]
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        if a != b:
            parent[max(a, b)] = min(a, b)
    labels = np.empty(rows.shape[0], np.int64)
    for k in range(rows.shape[0]):
        a = rows[k]
        while parent[a] != a:
            a = parent[a]
        labels[k] = a
    return labels


@numba.njit(cache=True)
def hungarian(cost: np.ndarray) -> np.ndarray:
    """Minimum-cost assignment of an (r, c) cost matrix with r <= c (Kuhn–Munkres with potentials, O(r²·c)).
    Returns (r,) the column of each row."""
    r, c = cost.shape
    u, v = np.zeros(r + 1), np.zeros(c + 1)
    owner = np.zeros(c + 1, np.int64)  # owner[j] = 1-based row holding column j (0: none)
    way = np.zeros(c + 1, np.int64)
    for i in range(1, r + 1):
        owner[0] = i
        j0 = 0
        slack = np.full(c + 1, np.inf)
        used = np.zeros(c + 1, np.bool_)
        while True:
            used[j0] = True
            i0, delta, j1 = owner[j0], np.inf, 0
            for j in range(1, c + 1):
                if not used[j]:
                    reduced = cost[i0 - 1, j - 1] - u[i0] - v[j]
                    if reduced < slack[j]:
                        slack[j], way[j] = reduced, j0
                    if slack[j] < delta:
                        delta, j1 = slack[j], j
            for j in range(c + 1):
                if used[j]:
                    u[owner[j]] += delta
                    v[j] -= delta
                else:
                    slack[j] -= delta
            j0 = j1
            if owner[j0] == 0:
                break
        while j0 != 0:
            j1 = way[j0]
            owner[j0] = owner[j1]
            j0 = j1
    assignment = np.empty(r, np.int64)
    for j in range(1, c + 1):
        if owner[j] != 0:
            assignment[owner[j] - 1] = j - 1
    return assignment


@numba.njit(cache=True)
def assign_pairs(rows: np.ndarray, cols: np.ndarray, similarity: np.ndarray, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Optimal assignment from candidate pairs: (K,) row and column indices into an N × M problem and their
    similarities (> 0); pairs not listed are not allowed. Returns (rows, cols) of the matching that maximises the
    summed similarity.

    Gating leaves the candidate graph in small connected groups, and the optimum of the whole problem is the
    union of the optima of its groups: a group of one pair is matched as it is; every other group is solved exactly
    by the Hungarian method (:func:`hungarian`) on its own small dense block. So the cost grows with the number of
    candidate pairs, not with N × M.
    """
    count = rows.shape[0]
    matched_rows, matched_cols = np.empty(count, np.int64), np.empty(count, np.int64)
    if count == 0:
        return matched_rows, matched_cols
    labels = _bipartite_components(rows, cols, n, m)
    order = np.argsort(labels, kind="mergesort")
    found = 0
    start = 0
    while start < count:
        stop = start + 1
        while stop < count and labels[order[stop]] == labels[order[start]]:
            stop += 1
        members = order[start:stop]
        if stop - start == 1:
            matched_rows[found], matched_cols[found] = rows[members[0]], cols[members[0]]
            found += 1
        else:
            group_rows, group_cols = np.unique(rows[members]), np.unique(cols[members])
            transpose = len(group_rows) > len(group_cols)  # the solver wants rows <= columns
            short, long = (group_cols, group_rows) if transpose else (group_rows, group_cols)
            cost = np.zeros((len(short), len(long)))  # −similarity; 0 = not allowed (same as unmatched)
            for k in members:
                a, b = np.searchsorted(group_rows, rows[k]), np.searchsorted(group_cols, cols[k])
                if transpose:
                    cost[b, a] = -similarity[k]
                else:
                    cost[a, b] = -similarity[k]
            assignment = hungarian(cost)
            for i in range(len(short)):
                if cost[i, assignment[i]] < 0:
                    row, col = (long[assignment[i]], short[i]) if transpose else (short[i], long[assignment[i]])
                    matched_rows[found], matched_cols[found] = row, col
                    found += 1
        start = stop
    return matched_rows[:found], matched_cols[:found]


def gate_pairs(filters: np.ndarray, boxes: np.ndarray, gate_sigmas: float, minimum: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidate (track, detection) pairs and their buffered IoU, for box filters (N, 11)
    (:mod:`detta_studio.track.kalman` rows of ``cx, cy, w, h``) and detections ``boxes`` (M, 4) ``x, y, w, h``.

    The buffered IoU of a pair is the IoU of the track's predicted box and the detection after both are grown on
    every side by the same margin, ``gate_sigmas`` times the track's predicted position standard deviation (px): the
    gate widens with Δt (lower frame rates, time lost) and with the person's size, and a margin of 0 is the plain
    IoU. Returns (K,) track rows, (K,) detection rows and their buffered IoU (>= ``minimum`` > 0).
    """
    return gate_pairs_compiled(filters, np.asarray(boxes, dtype=np.float64), gate_sigmas, minimum)


@numba.njit(cache=True)
def gate_pairs_compiled(filters: np.ndarray, boxes: np.ndarray, gate_sigmas: float, minimum: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`gate_pairs`, callable from other compiled kernels. Only boxes that can overlap are compared:
    detections sorted by their left edge, each track looks at those within its reach."""
    n, m = filters.shape[0], boxes.shape[0]
    capacity = 4 * (n + m) + 16
    pair_rows, pair_cols, pair_values = np.empty(capacity, np.int64), np.empty(capacity, np.int64), np.empty(capacity)
    count = 0
    if n == 0 or m == 0:
        return pair_rows[:0], pair_cols[:0], pair_values[:0]
    order = np.argsort(boxes[:, 0])
    lefts = boxes[order, 0]
    widest = boxes[:, 2].max()
    for i in range(n):
        g = gate_sigmas * np.sqrt(max(filters[i, 8], 0.0))  # the margin, px
        width, height = max(filters[i, 2], 1.0) + 2 * g, max(filters[i, 3], 1.0) + 2 * g  # sizes as state_to_boxes
        left, top = filters[i, 0] - width / 2, filters[i, 1] - height / 2
        first = np.searchsorted(lefts, left - widest - g)
        last = np.searchsorted(lefts, left + width + g, side="right")
        for k in range(first, last):
            j = order[k]
            other_left, other_top = boxes[j, 0] - g, boxes[j, 1] - g
            other_width, other_height = boxes[j, 2] + 2 * g, boxes[j, 3] + 2 * g
            overlap_w = min(left + width, other_left + other_width) - max(left, other_left)
            overlap_h = min(top + height, other_top + other_height) - max(top, other_top)
            if overlap_w <= 0 or overlap_h <= 0:
                continue
            intersection = overlap_w * overlap_h
            iou = intersection / (width * height + other_width * other_height - intersection)
            if iou < minimum:
                continue
            if count == capacity:
                capacity *= 2
                pair_rows, pair_cols, pair_values = (np.concatenate((pair_rows, np.empty(capacity - count, np.int64))),
                                                     np.concatenate((pair_cols, np.empty(capacity - count, np.int64))),
                                                     np.concatenate((pair_values, np.empty(capacity - count))))
            pair_rows[count], pair_cols[count], pair_values[count] = i, j, iou
            count += 1
    return pair_rows[:count], pair_cols[:count], pair_values[:count]


def new_ground_filters(ground_xy: np.ndarray, motion: MotionConfig, velocity: np.ndarray | None = None) -> np.ndarray:
    """(M, 7) ground-plane filter rows (kalman layout, m) at ``ground_xy`` (M, 2) moving at ``velocity`` (M, 2) m/s
    (default 0); all-NaN rows where the position or velocity is not finite (a track without a ground filter yet)."""
    rows = kalman.initial_rows(np.nan_to_num(ground_xy), motion.ground_meas_std_m, motion.ground_init_velocity_std_mps,
                               None if velocity is None else np.nan_to_num(velocity))
    known = np.isfinite(ground_xy).all(axis=1) & (True if velocity is None else np.isfinite(velocity).all(axis=1))
    rows[~known] = np.nan
    return rows


def update_ground_filters(filters: np.ndarray, rows: np.ndarray, ground_xy: np.ndarray, motion: MotionConfig) -> None:
    """Corrects the ground-plane filters (N, 7) of tracks ``rows`` (M,) with foot points ``ground_xy`` (M, 2) m, in
    place; a track without a filter yet (NaN row) starts one at its measurement; non-finite measurements are skipped."""
    finite = np.isfinite(ground_xy).all(axis=1)
    rows, ground_xy = rows[finite], ground_xy[finite]
    fresh = np.isnan(filters[rows, 0])
    filters[rows[fresh]] = new_ground_filters(ground_xy[fresh], motion)
    kalman.update(filters, rows[~fresh], ground_xy[~fresh], np.full(int((~fresh).sum()), motion.ground_meas_std_m))
