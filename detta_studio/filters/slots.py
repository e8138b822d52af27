"""Which row ("slot") of some state arrays belongs to which track, kept in step with the tracker.

A track keeps its slot for its whole life; an ended track frees its slot and the next new track reuses it, so
following the tracker costs work proportional to the tracks that started or ended in a frame, not to all tracks
(no re-ordering of the state arrays). The arrays grow (rarely) when more tracks are alive than slots exist, and
shrink when more than half the slots are free. Every lookup is one vectorised ``searchsorted``.

One table can serve several owners of per-track state (the head and skeleton filter banks and their schedulers):
each :meth:`TrackSlots.subscribe` s a callback that applies a :class:`SlotChange` to its arrays, the first
:meth:`TrackSlots.sync` of a frame notifies them all, and the later ones (same ids) cost one comparison.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

MIN_CAPACITY = 16


@dataclass(frozen=True)
class SlotChange:
    """What the owner of state arrays must do after :meth:`TrackSlots.sync`.

    ``source``: None, or (S_new,) int: re-index every state array so that new slot i holds old slot ``source[i]``
    (-1 = a blank slot) — when the arrays grow or are compacted. ``started``: slots (after re-indexing) that now
    belong to a new track: reset them. ``ended``: slots whose track ended (already free; reset them too).
    """

    source: np.ndarray | None
    started: np.ndarray
    ended: np.ndarray


class TrackSlots:
    """Slot of each live track id. ``ids``: (S,) id per slot, -1 for a free slot. ``slots``: (N,) slot of each
    id given to the last :meth:`sync`, in that order."""

    def __init__(self) -> None:
        self._subscribers: list[Callable[[SlotChange], None]] = []
        self.ids = np.full(0, -1, np.int64)
        self.slots = np.zeros(0, np.int64)
        self._given = np.zeros(0, np.int64)  # the ids of the last sync, as given
        self._sorted_ids = np.zeros(0, np.int64)  # live ids, sorted
        self._sorted_slots = np.zeros(0, np.int64)  # their slots

    @property
    def capacity(self) -> int:
        return len(self.ids)

    def subscribe(self, apply: Callable[[SlotChange], None]) -> None:
        """Calls ``apply`` with every future change; right now with one that sizes the subscriber's arrays to the
        table (every live track new to it)."""
        self._subscribers.append(apply)
        apply(SlotChange(np.full(self.capacity, -1, np.int64), np.flatnonzero(self.ids >= 0), np.zeros(0, np.int64)))

    def sync(self, track_ids: np.ndarray) -> SlotChange | None:
        """Follows the tracker: ``track_ids`` (N,) are the live tracks of this frame. Returns None when they are the
        same as last time, else the :class:`SlotChange`, which every subscriber has been given. Raises ValueError
        on repeated ids."""
        ids = np.asarray(track_ids, dtype=np.int64).reshape(-1)
        if len(ids) == len(self._given) and np.array_equal(ids, self._given):
            return None
        order = np.argsort(ids, kind="stable")  # trackers list ids nearly sorted: this is fast
        sorted_ids = ids[order]
        if len(ids) > 1 and np.any(sorted_ids[1:] == sorted_ids[:-1]):
            raise ValueError(f"track ids repeat within one frame: {ids.tolist()}")
        sorted_slots, position = self._find(sorted_ids)
        still_alive = np.zeros(len(self._sorted_ids), bool)
        still_alive[position[sorted_slots >= 0]] = True
        ended = self._sorted_slots[~still_alive]
        self.ids[ended] = -1
        new = sorted_slots < 0
        source = None
        free = np.flatnonzero(self.ids < 0)
        if new.sum() > len(free):
            source = self._grow(len(ids))  # slot numbers stay: ``ended`` still names the right slots
        elif len(ids) < self.capacity // 2 and self.capacity > MIN_CAPACITY:
            source, sorted_slots = self._compact(sorted_slots, len(ids))
            ended = np.zeros(0, np.int64)  # compaction dropped them
        free = np.flatnonzero(self.ids < 0)
        started = free[: new.sum()]
        sorted_slots = sorted_slots.copy()
        sorted_slots[new] = started
        self.ids[started] = sorted_ids[new]
        self._sorted_ids, self._sorted_slots = sorted_ids, sorted_slots
        self.slots = np.empty(len(ids), np.int64)
        self.slots[order] = sorted_slots
        self._given = ids.copy()
        change = SlotChange(source, started, ended)
        for apply in self._subscribers:
            apply(change)
        return change

    def slots_of(self, ids: np.ndarray) -> np.ndarray:
        """(M,) slot of each id, -1 for ids that are not live."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        if len(ids) == len(self._given) and np.array_equal(ids, self._given):
            return self.slots
        return self._find(ids)[0]

    def _find(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(slot of each id or -1, its position in the sorted live ids)."""
        if len(self._sorted_ids) == 0:
            return np.full(len(ids), -1, np.int64), np.zeros(len(ids), np.int64)
        position = np.minimum(np.searchsorted(self._sorted_ids, ids), len(self._sorted_ids) - 1)
        return np.where(self._sorted_ids[position] == ids, self._sorted_slots[position], -1), position

    @staticmethod
    def _capacity_for(live: int) -> int:
        """Slots for ``live`` tracks, a few spare so that births do not grow the table every frame (not many: the
        filters compute every slot)."""
        return max(MIN_CAPACITY, live + live // 16)

    def _grow(self, live: int) -> np.ndarray:
        capacity = self._capacity_for(live)
        source = np.concatenate([np.arange(self.capacity), np.full(capacity - self.capacity, -1)])
        self.ids = np.concatenate([self.ids, np.full(capacity - len(self.ids), -1, np.int64)])
        return source

    def _compact(self, sorted_slots: np.ndarray, live: int) -> tuple[np.ndarray, np.ndarray]:
        """Moves the surviving tracks into the first slots of a smaller table."""
        capacity = self._capacity_for(live)
        kept = sorted_slots[sorted_slots >= 0]
        source = np.full(capacity, -1, np.int64)
        source[: len(kept)] = kept
        renumber = np.full(self.capacity, -1, np.int64)
        renumber[kept] = np.arange(len(kept))
        new_ids = np.full(capacity, -1, np.int64)
        new_ids[: len(kept)] = self.ids[kept]
        self.ids = new_ids
        return source, np.where(sorted_slots >= 0, renumber[np.maximum(sorted_slots, 0)], -1)


def reindex_rows(array: np.ndarray, source: np.ndarray, fill: float | bool | int = 0) -> np.ndarray:
    """(S_old, ...) array → (S_new, ...) with row i = ``array[source[i]]``, or ``fill`` where ``source[i] == -1``."""
    kept = source >= 0
    result = np.full((len(source), *array.shape[1:]), fill, array.dtype)
    result[kept] = array[source[kept]]
    return result
