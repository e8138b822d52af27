"""The batch of scalar filters every temporal filter of the project is built on.

A :class:`TemporalFilter` holds ``N`` rows (one per track) of ``D`` independent scalar filters (columns: e.g. the
x and y of 8 joints, or one head angle). All state lives in ``(N, D)`` float arrays, so one numpy call advances or
updates every track and attribute at once. Subclasses define the math in :meth:`_predict` / :meth:`_update` /
:meth:`_initialise` on whole arrays; this base class owns the row bookkeeping (adding, dropping, resetting rows),
which columns are angles, and the time since each cell was last observed.

Units: whatever the columns hold (pixels, radians); time in seconds. Angular columns hold values in (-pi, pi]
and use wrapped residuals.
"""

from __future__ import annotations

import numpy as np

from detta_studio.filters.slots import reindex_rows
from detta_studio.geometry import wrap_angle


def wrap_columns(values: np.ndarray, angular: np.ndarray) -> np.ndarray:
    """Wraps the angular columns of an (..., D) array to (-pi, pi]; ``angular`` is (D,) bool. Returns a new array."""
    if not angular.any():
        return values
    if angular.all():
        return wrap_angle(values)
    return np.where(angular, wrap_angle(values), values)


class TemporalFilter:
    """``N`` rows × ``D`` columns of independent scalar filters with a shared clock.

    ``columns``: D. ``angular``: (D,) bool or a bool for all, True where a column is an angle (radians).
    ``state_names``: names of the (N, D) float arrays making up a subclass's state (re-indexed with the rows).

    Life cycle of a cell (row, column): uninitialised until its first observation, which sets the state to that
    observation (:meth:`_initialise`); afterwards every :meth:`predict` advances it and every :meth:`update`
    folds an observation in. ``since_update_s`` (N, D) counts seconds since the last observation of each cell.
    """

    state_names: tuple[str, ...] = ()

    def __init__(self, columns: int, angular: bool | np.ndarray = False) -> None:
        self.columns = int(columns)
        self.angular = np.broadcast_to(np.asarray(angular, bool), (self.columns,)).copy()
        self._has_angles = bool(self.angular.any())
        self.initialised = np.zeros((0, self.columns), bool)
        self.since_update_s = np.zeros((0, self.columns))
        for name in self.state_names:
            setattr(self, name, np.zeros((0, self.columns)))

    # -- rows ---------------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.initialised)

    def _arrays(self) -> tuple[str, ...]:
        return ("initialised", "since_update_s", *self.state_names)

    def reindex(self, source: np.ndarray) -> None:
        """Rearranges the rows: the new row i is the old row ``source[i]``, or a fresh uninitialised row where
        ``source[i] == -1``. Old rows not named are dropped."""
        source = np.asarray(source, dtype=np.int64)
        for name in self._arrays():
            setattr(self, name, reindex_rows(getattr(self, name), source))

    def add_rows(self, count: int) -> None:
        """Appends ``count`` uninitialised rows."""
        self.reindex(np.concatenate([np.arange(len(self)), np.full(max(count, 0), -1)]))

    def reset_rows(self, rows: np.ndarray) -> None:
        """Forgets everything about ``rows``: they start again from their next observation."""
        self.initialised[rows] = False
        self.since_update_s[rows] = 0.0

    # -- the filter ---------------------------------------------------------------------------------------------
    @property
    def value(self) -> np.ndarray:
        """(N, D) current estimate; NaN where a cell has never been observed."""
        return np.where(self.initialised, self._value(), np.nan)

    def estimate(self) -> np.ndarray:
        """(N, D) current estimate, also where uninitialised (meaningless there): :attr:`value` without the mask."""
        return self._value()

    def predict(self, dt_s: float | np.ndarray) -> None:
        """Advances every initialised cell by ``dt_s`` seconds (scalar or (N,) per row) with the motion model."""
        dt = np.asarray(dt_s, dtype=np.float64)
        dt = dt if dt.ndim == 0 else dt[:, None]
        self._predict(dt)
        self.since_update_s += dt

    def update(self, rows: np.ndarray, z: np.ndarray, observed: np.ndarray, weight: np.ndarray | None = None) -> None:
        """Folds observations into ``rows`` (M,) int: ``z`` (M, D) values, ``observed`` (M, D) bool (False cells are
        left as predicted), ``weight`` (M, D) in [0, 1] or None for 1 (scales the gain: a confidence-weighted
        update; 0 = ignore). Cells observed for the first time are initialised to ``z``."""
        rows, z, observed, weight = self._index(rows, z, observed, weight)
        observed = observed & np.isfinite(z)
        w: float | np.ndarray = 1.0
        if weight is not None:
            w = np.clip(weight, 0.0, 1.0)
            observed &= w > 0
        z = self.wrap(z)
        initialised = self.initialised[rows]
        fresh = observed & ~initialised
        folded = observed & initialised
        if folded.all():
            self._update(rows, z, None, w)
        elif folded.any():
            self._update(rows, z, folded, w)
        if fresh.any():
            self._initialise(rows, z, fresh)
        self.initialised[rows] = initialised | observed
        self.since_update_s[rows] *= ~observed

    def _index(self, rows, z, observed, weight) -> tuple:
        """The update's rows as an index, with its arrays. When the rows cover most of the filter, the observations
        are spread over all rows instead (a plain slice: no gather/scatter of every state array)."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        z = np.asarray(z, dtype=np.float64)
        observed = np.asarray(observed, bool)
        weight = None if weight is None else np.asarray(weight, dtype=np.float64)
        n = len(self)
        if len(rows) == n and n and np.array_equal(rows, np.arange(n)):
            return slice(None), z, observed, weight
        if 2 * len(rows) < n:
            return rows, z, observed, weight
        full_z = np.zeros((n, self.columns))
        full_z[rows] = z
        full_observed = np.zeros((n, self.columns), bool)
        full_observed[rows] = observed
        full_weight = None
        if weight is not None:
            full_weight = np.zeros((n, self.columns))
            full_weight[rows] = weight
        return slice(None), full_z, full_observed, full_weight

    def wrap(self, values: np.ndarray) -> np.ndarray:
        """Wraps the angular columns of (M, D) ``values`` to (-pi, pi]."""
        return wrap_columns(values, self.angular) if self._has_angles else values

    def residual(self, z: np.ndarray, predicted: np.ndarray, observed: np.ndarray | None = None) -> np.ndarray:
        """z − predicted, wrapped to (-pi, pi] in angular columns; 0 where not ``observed`` (None = all)."""
        r = self.wrap(z - predicted)
        return r if observed is None else np.where(observed, r, 0.0)

    # -- what subclasses define ---------------------------------------------------------------------------------
    def _value(self) -> np.ndarray:
        raise NotImplementedError

    def _predict(self, dt: np.ndarray) -> None:
        raise NotImplementedError

    def _update(self, rows: np.ndarray | slice, z: np.ndarray, observed: np.ndarray | None, weight: float | np.ndarray) -> None:
        """Folds (M, D) ``z`` into ``rows`` (an index array or a slice) where ``observed`` (None = every cell;
        ``weight``: 1.0 or (M, D)); ``self.since_update_s[rows]`` is still the time since
        each cell's previous observation (the interval the residual built up over)."""
        raise NotImplementedError

    def _initialise(self, rows: np.ndarray | slice, z: np.ndarray, fresh: np.ndarray) -> None:
        """Sets the state of the cells ``fresh`` (M, D) of ``rows`` from their first observation ``z``."""
        raise NotImplementedError
