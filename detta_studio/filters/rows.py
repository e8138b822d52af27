"""Rows keyed by track id: which row of a state array belongs to which track, kept in step with the tracker.

Used by :class:`~detta_studio.filters.bank.FilterBank` and the free-flight scheduler. Every lookup is one
vectorised ``searchsorted``; no Python loop over tracks.
"""

from __future__ import annotations

import numpy as np


class TrackRows:
    """The ids of the rows of some state arrays, in row order."""

    def __init__(self) -> None:
        self.ids = np.zeros(0, np.int64)
        self._order = np.zeros(0, np.int64)  # argsort of ids, for lookups

    def __len__(self) -> int:
        return len(self.ids)

    def sync(self, track_ids: np.ndarray) -> np.ndarray | None:
        """Makes row i belong to ``track_ids[i]`` (N,) int. Returns None when nothing changed, else the (N,)
        ``source`` index: the old row of each id, -1 for a new id (the caller re-indexes its arrays with it; old
        rows not named belong to tracks that ended and are dropped). Raises ValueError on repeated ids."""
        ids = np.asarray(track_ids, dtype=np.int64).reshape(-1)
        if len(ids) == len(self.ids) and np.array_equal(ids, self.ids):
            return None
        if len(np.unique(ids)) != len(ids):
            raise ValueError(f"track ids repeat within one frame: {ids.tolist()}")
        source = self.rows_of(ids)
        self.ids = ids.copy()
        self._order = np.argsort(self.ids, kind="stable")
        return source

    def rows_of(self, ids: np.ndarray) -> np.ndarray:
        """(M,) row of each id in ``ids``, -1 for ids that have no row."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        if len(self.ids) == 0:
            return np.full(len(ids), -1, np.int64)
        sorted_ids = self.ids[self._order]
        position = np.minimum(np.searchsorted(sorted_ids, ids), len(sorted_ids) - 1)
        return np.where(sorted_ids[position] == ids, self._order[position], -1)


def reindex_rows(array: np.ndarray, source: np.ndarray, fill: float | bool | int = 0) -> np.ndarray:
    """(N_old, ...) array → (N_new, ...) with row i = ``array[source[i]]``, or ``fill`` where ``source[i] == -1``."""
    kept = source >= 0
    result = np.full((len(source), *array.shape[1:]), fill, array.dtype)
    result[kept] = array[source[kept]]
    return result
