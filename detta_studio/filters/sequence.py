"""Running a filter over one whole sequence: the simplest way to use the filters outside the pipeline.

Example — smooth a head yaw sequence annotated on some frames only, and fill the gaps with the g-h
filter's predictions (what the annotation tool does between keyframes)::

    from detta_studio.filters import GHFilter, filter_sequence
    times = np.arange(10) / 25.0                      # s
    yaw = np.full((10, 1), np.nan); yaw[[0, 4, 9], 0] = [0.1, 0.5, 1.2]   # rad, NaN = no observation
    estimate = filter_sequence(GHFilter(1, g=0.5, h=0.02, angular=True), times, yaw)   # (10, 1)
"""

from __future__ import annotations

import numpy as np

from detta_studio.filters.base import TemporalFilter


def filter_sequence(filter: TemporalFilter, times_s: np.ndarray, values: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Runs a fresh one-row ``filter`` forward over ``values`` (T, D) observed at ``times_s`` (T,) seconds
    (increasing); NaN cells are not observed and get the filter's prediction. ``weights`` (T, D) in [0, 1] or
    None. Returns (T, D) estimates after each step (NaN before a column's first observation)."""
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != filter.columns:
        raise ValueError(f"values: expected shape (T, {filter.columns}), got {values.shape}")
    times = np.asarray(times_s, dtype=np.float64).reshape(-1)
    if len(times) != len(values):
        raise ValueError(f"times_s has {len(times)} entries for {len(values)} rows of values")
    if np.any(np.diff(times) < 0):
        raise ValueError("times_s must not decrease")
    filter.reindex(np.full(1, -1))
    row = np.zeros(1, np.int64)
    estimates = np.empty_like(values)
    previous = times[0] if len(times) else 0.0
    for step, (time, z) in enumerate(zip(times, values)):
        filter.predict(time - previous)
        previous = time
        weight = None if weights is None else np.asarray(weights[step], dtype=np.float64)[None]
        filter.update(row, z[None], np.isfinite(z)[None], weight)
        estimates[step] = filter.value[0]
    return estimates
