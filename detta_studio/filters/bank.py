"""Per-track filters keyed by track id, on the pipeline's clock.

A :class:`FilterBank` owns one :class:`~detta_studio.filters.base.TemporalFilter` whose row i belongs to the
track ``ids[i]``. Each frame, :meth:`FilterBank.step`:

1. follows the tracker: a row is created for every new id (uninitialised until its first observation), dropped
   when its id leaves the tracker's output; an id switch therefore starts a fresh filter;
2. predicts all rows by Δt, taken from the frame timestamps;
3. folds in the observations of the tracks analysed in this frame (a subset, possibly none: free-flight).

Besides the filter it keeps, per cell, the last observation and the observed rate of change (units/s, from
consecutive observations), which the adaptive scheduler reads as the track's motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detta_studio.filters.base import TemporalFilter
from detta_studio.filters.rows import TrackRows, reindex_rows


@dataclass(frozen=True)
class BankOutput:
    """The bank after one step, rows in the order of the ``track_ids`` given to :meth:`FilterBank.step`.

    ``values``: (N, D) estimates (NaN where never observed). ``valid``: (N, D) bool, observed at least once and
    not longer ago than ``max_prediction_s``. ``updated``: (N,) bool, an observation was folded in this frame
    (False = a prediction only). ``since_update_s``: (N, D) seconds since each cell's last observation.
    """

    values: np.ndarray
    valid: np.ndarray
    updated: np.ndarray
    since_update_s: np.ndarray


class FilterBank:
    """``filter``: the batch of scalar filters (its rows are managed here). ``max_prediction_s``: a cell not
    observed for longer than this is reported invalid (its prediction has drifted too far to trust)."""

    def __init__(self, filter: TemporalFilter, max_prediction_s: float = np.inf) -> None:
        self.filter = filter
        self.max_prediction_s = float(max_prediction_s)
        self.rows = TrackRows()
        self.timestamp_ns: int | None = None
        columns = filter.columns
        self.last_observation = np.zeros((0, columns))  # (N, D) the last observed value of each cell
        self.rate = np.zeros((0, columns))  # (N, D) |change| between the last two observations / their interval, units/s
        self.last_confidence = np.zeros((0, columns))  # (N, D) the confidence that came with the last observation

    @property
    def ids(self) -> np.ndarray:
        return self.rows.ids

    def reset(self) -> None:
        """Forgets every track (a new recording)."""
        self._sync(np.zeros(0, np.int64))
        self.timestamp_ns = None

    def step(self, track_ids: np.ndarray, timestamp_ns: int, observed_ids: np.ndarray | None = None,
             z: np.ndarray | None = None, observed: np.ndarray | None = None, weight: np.ndarray | None = None,
             confidence: np.ndarray | None = None) -> BankOutput:
        """Advances the bank to ``timestamp_ns`` for the live ``track_ids`` (N,) and folds in observations.

        ``observed_ids`` (M,) int, ``z`` (M, D), ``observed`` (M, D) bool (None = all finite cells), ``weight``
        (M, D) in [0, 1] or None (the update's gain scale), ``confidence`` (M, D) or None: kept with the last
        observation for the output (1 when None). Observations of ids that are not live are ignored. Raises ValueError when time
        runs backwards.
        """
        self._sync(track_ids)
        dt_s = 0.0 if self.timestamp_ns is None else (int(timestamp_ns) - self.timestamp_ns) * 1e-9
        if dt_s < 0:
            raise ValueError(f"timestamps must not decrease: {timestamp_ns} ns after {self.timestamp_ns} ns")
        self.timestamp_ns = int(timestamp_ns)
        self.filter.predict(dt_s)
        updated = np.zeros(len(self.rows), bool)
        if observed_ids is not None and len(observed_ids):
            rows = self.rows.rows_of(observed_ids)
            live = rows >= 0
            rows = rows[live]
            z = np.asarray(z, dtype=np.float64)[live]
            observed = np.isfinite(z) if observed is None else np.asarray(observed, bool)[live] & np.isfinite(z)
            weight = None if weight is None else np.asarray(weight, dtype=np.float64)[live]
            confidence = 1.0 if confidence is None else np.asarray(confidence, dtype=np.float64)[live]
            if weight is not None:
                observed &= weight > 0
            self._track_rate(rows, z, observed)
            self.filter.update(rows, z, observed, weight)
            self.last_confidence[rows] = np.where(observed, confidence, self.last_confidence[rows])
            updated[rows] = observed.any(axis=1)
        since = self.filter.since_update_s
        return BankOutput(self.filter.value, self.filter.initialised & (since <= self.max_prediction_s), updated, since)

    def rate_of(self, track_ids: np.ndarray) -> np.ndarray:
        """(M, D) observed rate of change (units/s) of each id's cells; 0 for ids without a row."""
        rows = self.rows.rows_of(track_ids)
        if len(self.rows) == 0:
            return np.zeros((len(rows), self.filter.columns))
        return np.where(rows[:, None] >= 0, self.rate[np.maximum(rows, 0)], 0.0)

    def _sync(self, track_ids: np.ndarray) -> None:
        source = self.rows.sync(track_ids)
        if source is None:
            return
        self.filter.reindex(source)
        self.last_observation = reindex_rows(self.last_observation, source)
        self.rate = reindex_rows(self.rate, source)
        self.last_confidence = reindex_rows(self.last_confidence, source)

    def _track_rate(self, rows: np.ndarray, z: np.ndarray, observed: np.ndarray) -> None:
        seen_before = observed & self.filter.initialised[rows]
        interval = self.filter.since_update_s[rows]
        change = np.abs(self.filter.residual(np.where(observed, z, 0.0), self.last_observation[rows]))
        with np.errstate(divide="ignore", invalid="ignore"):
            rate = np.where(seen_before & (interval > 0), change / interval, self.rate[rows])
        self.rate[rows] = np.where(observed & ~seen_before, 0.0, rate)
        self.last_observation[rows] = np.where(observed, z, self.last_observation[rows])
