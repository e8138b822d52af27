"""A constant-velocity Kalman filter, batched over (N, D) independent scalar cells.

State per cell ``(x, v)`` with covariance ``P = [[p00, p01], [p01, p11]]``. The *continuous white-noise
acceleration* model, of spectral density ``q`` (units²/s³), gives over ``dt`` seconds (the trackers' box filters,
:mod:`detta_studio.track.kalman`, use the *piecewise-constant white acceleration* model instead)::

    x = x + v·dt
    P = F P Fᵀ + q·[[dt³/3, dt²/2], [dt²/2, dt]]        F = [[1, dt], [0, 1]]

An observation ``z`` with variance ``r / w`` (units²; ``w`` the confidence weight in (0, 1])::

    y = z − x (wrapped for angles)    S = p00 + r/w    K = (p00, p01) / S
    x += K0·y    v += K1·y    P = (I − K H) P

The first observation sets ``x = z, v = 0, P = diag(r, initial_velocity_var)``. Its steady-state gains play the
role of g and h of the g-h filter, derived from the noise levels instead of set by hand.
"""

from __future__ import annotations

import numpy as np

from detta_studio.filters.base import TemporalFilter


class KalmanCVFilter(TemporalFilter):
    """``q``: acceleration noise density (units²/s³), ``r``: observation variance (units²),
    ``initial_velocity_var``: variance of the unknown velocity at the first observation ((units/s)²).
    Each a scalar or (D,) per column."""

    state_names = ("x", "v", "p00", "p01", "p11")

    def __init__(self, columns: int, q: float | np.ndarray, r: float | np.ndarray, initial_velocity_var: float | np.ndarray,
                 angular: bool | np.ndarray = False) -> None:
        super().__init__(columns, angular)
        shape = (self.columns,)
        self.q = np.broadcast_to(np.asarray(q, dtype=np.float64), shape).copy()
        self.r = np.broadcast_to(np.asarray(r, dtype=np.float64), shape).copy()
        self.initial_velocity_var = np.broadcast_to(np.asarray(initial_velocity_var, dtype=np.float64), shape).copy()
        self.x: np.ndarray
        self.v: np.ndarray
        self.p00: np.ndarray
        self.p01: np.ndarray
        self.p11: np.ndarray

    def _value(self) -> np.ndarray:
        return self.x

    @property
    def std(self) -> np.ndarray:
        """(N, D) predicted standard deviation of the value (units); NaN where uninitialised."""
        return np.where(self.initialised, np.sqrt(np.maximum(self.p00, 0.0)), np.nan)

    def _predict(self, dt: np.ndarray) -> None:
        q = self.q
        self.x = self.wrap(self.x + self.v * dt)
        self.p00 = self.p00 + dt * (2.0 * self.p01 + dt * self.p11) + q * dt**3 / 3.0
        self.p01 = self.p01 + dt * self.p11 + q * dt**2 / 2.0
        self.p11 = self.p11 + q * dt

    def _update(self, rows, z, observed, weight) -> None:
        p00, p01, p11 = self.p00[rows], self.p01[rows], self.p11[rows]  # views when rows is a slice: read all first
        with np.errstate(divide="ignore"):
            noise = self.r / weight if observed is None else np.where(observed, self.r / weight, np.inf)
        s = p00 + noise
        k0, k1 = p00 / s, p01 / s  # 0 where not observed (infinite noise)
        y = self.residual(z, self.x[rows], observed)
        new_p = ((1.0 - k0) * p00, (1.0 - k0) * p01, p11 - k1 * p01)
        self.x[rows] = self.wrap(self.x[rows] + k0 * y)
        self.v[rows] += k1 * y
        self.p00[rows], self.p01[rows], self.p11[rows] = new_p

    def _initialise(self, rows: np.ndarray, z: np.ndarray, fresh: np.ndarray) -> None:
        for name, start in (("x", z), ("v", 0.0), ("p00", self.r), ("p01", 0.0), ("p11", self.initial_velocity_var)):
            array = getattr(self, name)
            array[rows] = np.where(fresh, start, array[rows])
