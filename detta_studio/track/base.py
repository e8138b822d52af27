"""What every tracker shares: cleaning detections, the clock (Δt from timestamps), ground-plane positions.

Bad input handling, the same for all trackers (tested in ``tests/track/test_tracker_bad_input.py``):

* detection rows whose box or score is not finite, or whose width or height is <= 0, are dropped before tracking;
* an empty :class:`Detections` is a frame without detections (tracks are predicted, missed, and may be lost);
* a timestamp equal to the previous one (duplicated frame time) gives Δt = 0: no prediction, association and
  correction run on the current state;
* a timestamp earlier than the previous one raises :class:`DettaError` naming both (call ``reset()`` when a clock
  really jumps back, e.g. between recordings).
"""

from __future__ import annotations

import numba
import numpy as np

from detta_studio.errors import DettaError
from detta_studio.geometry import foot_points, pixels_to_ground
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


def enlarge(boxes: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """(N, 4) boxes ``x, y, w, h`` scaled about their centres by (N,) factors."""
    grow = (factor - 1.0)[:, None] * boxes[:, 2:]
    return np.concatenate([boxes[:, :2] - grow / 2, boxes[:, 2:] + grow], axis=1)
