"""Per-track filters keyed by track id, on the pipeline's clock.

A :class:`FilterBank` owns one :class:`~detta_studio.filters.base.TemporalFilter` whose rows are slots
(:mod:`~detta_studio.filters.slots`): slot i belongs to the track ``ids[i]`` (-1 = free). Each frame,
:meth:`FilterBank.step`:

1. follows the tracker: every new id gets a fresh slot (uninitialised until its first observation); an id that
   leaves the tracker's output frees its slot. An id switch therefore starts a fresh filter;
2. predicts all slots by Δt, taken from the frame timestamps;
3. folds in the observations of the tracks analysed in this frame (a subset, possibly none: free-flight).

Besides the filter it keeps ``extras``: per-slot arrays its user fills (e.g. the confidence of the last
observation), re-indexed with the slots; and, with ``track_motion``, the observed rate of change per cell
(units/s, from consecutive observations), which the adaptive scheduler reads as the track's motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detta_studio.filters.base import TemporalFilter
from detta_studio.filters.slots import SlotChange, TrackSlots, reindex_rows


@dataclass(frozen=True)
class BankOutput:
    """The bank after one step, one row per slot (S >= live tracks).

    ``ids``: (S,) track id of each slot, -1 for a free slot. ``values``: (S, D) estimates (NaN where never
    observed). ``valid``: (S, D) bool, a live track's cell observed at least once and not longer ago than
    ``max_prediction_s``. ``updated``: (S,) bool, an observation was folded in this frame (False = a prediction
    only). ``observed_slots``: (M,) slot of each observation row given to the step, -1 for ids not live.
    ``all_valid``: every slot is live and every cell valid (lets users skip masking). The arrays may share
    memory with the bank's state: read them before the next step.
    """

    ids: np.ndarray
    values: np.ndarray
    valid: np.ndarray
    updated: np.ndarray
    observed_slots: np.ndarray
    all_valid: bool


class FilterBank:
    """``filter``: the batch of scalar filters (its rows are managed here). ``max_prediction_s``: a cell not
    observed for longer than this is reported invalid (its prediction has drifted too far to trust).
    ``track_motion``: keep :attr:`rate` up to date (for the adaptive scheduler). ``extra_columns``: name →
    columns of the float arrays in :attr:`extras` ((S, columns), 0 for a new track). ``slots``: a slot table
    shared with other per-track state (default: its own)."""

    def __init__(self, filter: TemporalFilter, max_prediction_s: float = np.inf, track_motion: bool = False,
                 extra_columns: dict[str, int] | None = None, slots: TrackSlots | None = None) -> None:
        self.filter = filter
        self.max_prediction_s = float(max_prediction_s)
        self.track_motion = bool(track_motion)
        self.timestamp_ns: int | None = None
        columns = filter.columns
        self.extras = {name: np.zeros((0, count)) for name, count in (extra_columns or {}).items()}
        self.last_observation = np.zeros((0, columns))  # (S, D) the last observed value (track_motion only)
        self.rate = np.zeros((0, columns))  # (S, D) |change| between the last two observations / interval, units/s
        self.slots = TrackSlots() if slots is None else slots
        self.slots.subscribe(self._apply)

    @property
    def ids(self) -> np.ndarray:
        """(S,) track id of each slot, -1 for free slots."""
        return self.slots.ids

    def reset(self) -> None:
        """Forgets every track (a new recording; with a shared slot table, every subscriber forgets them)."""
        self.slots.sync(np.zeros(0, np.int64))
        self.timestamp_ns = None

    def step(self, track_ids: np.ndarray, timestamp_ns: int, observed_ids: np.ndarray | None = None,
             z: np.ndarray | None = None, observed: np.ndarray | None = None, weight: np.ndarray | None = None) -> BankOutput:
        """Advances the bank to ``timestamp_ns`` for the live ``track_ids`` (N,) and folds in observations.

        ``observed_ids`` (M,) int, ``z`` (M, D), ``observed`` (M, D) bool (None = all finite cells), ``weight``
        (M, D) in [0, 1] or None (the update's gain scale). Observations of ids that are not live are ignored.
        Raises ValueError when time runs backwards or ids repeat.
        """
        self.slots.sync(track_ids)
        dt_s = 0.0 if self.timestamp_ns is None else (int(timestamp_ns) - self.timestamp_ns) * 1e-9
        if dt_s < 0:
            raise ValueError(f"timestamps must not decrease: {timestamp_ns} ns after {self.timestamp_ns} ns")
        self.timestamp_ns = int(timestamp_ns)
        self.filter.predict(dt_s)
        updated = np.zeros(self.slots.capacity, bool)
        observed_slots = np.zeros(0, np.int64)
        if observed_ids is not None and len(observed_ids):
            observed_slots = self.slots.slots_of(observed_ids)
            slots = observed_slots
            z = np.asarray(z, dtype=np.float64)
            observed = np.isfinite(z) if observed is None else np.asarray(observed, bool)
            weight = None if weight is None else np.asarray(weight, dtype=np.float64)
            live = slots >= 0
            if not live.all():
                slots, z, observed = slots[live], z[live], observed[live]
                weight = None if weight is None else weight[live]
            if weight is not None:
                observed &= weight > 0
            if self.track_motion:
                self._track_rate(slots, z, observed)
            self.filter.update(slots, z, observed, weight)
            updated[slots] = observed.any(axis=1)
        initialised = self.filter.initialised
        valid = initialised & (self.filter.since_update_s <= self.max_prediction_s)
        all_valid = bool(valid.all())
        values = self.filter.estimate() if all_valid else self.filter.value
        return BankOutput(self.slots.ids, values, valid, updated, observed_slots, all_valid and bool((self.slots.ids >= 0).all()))

    def rate_of(self, track_ids: np.ndarray) -> np.ndarray:
        """(M, D) observed rate of change (units/s) of each id's cells; 0 for ids without a slot (or without
        ``track_motion``)."""
        slots = self.slots.slots_of(track_ids)
        if self.slots.capacity == 0 or not self.track_motion:
            return np.zeros((len(slots), self.filter.columns))
        return np.where(slots[:, None] >= 0, self.rate[np.maximum(slots, 0)], 0.0)

    def _apply(self, change: SlotChange) -> None:
        if change.source is not None:
            self.filter.reindex(change.source)
            self.extras = {name: reindex_rows(array, change.source) for name, array in self.extras.items()}
            if self.track_motion:
                self.last_observation = reindex_rows(self.last_observation, change.source)
                self.rate = reindex_rows(self.rate, change.source)
        reset = np.concatenate([change.started, change.ended])
        self.filter.reset_rows(reset)
        for array in self.extras.values():
            array[reset] = 0.0
        if self.track_motion:
            self.rate[reset] = 0.0

    def _track_rate(self, slots: np.ndarray, z: np.ndarray, observed: np.ndarray) -> None:
        observed = observed & np.isfinite(z)
        seen_before = observed & self.filter.initialised[slots]
        interval = self.filter.since_update_s[slots]
        change = np.abs(self.filter.residual(np.where(observed, z, 0.0), self.last_observation[slots]))
        with np.errstate(divide="ignore", invalid="ignore"):
            rate = np.where(seen_before & (interval > 0), change / interval, self.rate[slots])
        self.rate[slots] = np.where(observed & ~seen_before, 0.0, rate)
        self.last_observation[slots] = np.where(observed, z, self.last_observation[slots])
