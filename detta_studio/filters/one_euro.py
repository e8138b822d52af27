"""The One Euro filter (Casiez, Roussel, Vogel, CHI 2012), batched over (N, D) cells.

A low-pass filter whose cutoff rises with speed: smooth when still, little lag when moving. With an observation
``z`` after ``T`` seconds (time since the cell's previous observation)::

    a(fc)  = 1 / (1 + 1 / (2·pi·fc·T))
    dz     = (z − x) / T                              (wrapped residual for angles)
    dx     = dx + a(d_cutoff)·(dz − dx)               filtered speed, units/s
    fc     = min_cutoff + beta·|dx|                   Hz
    x      = x + a(fc)·w·(z − x)                      w: confidence weight in [0, 1]

It has no motion model: between observations (free-flight) it holds its value, like ``keep``.
"""

from __future__ import annotations

import numpy as np

from detta_studio.filters.base import TemporalFilter


def smoothing_factor(cutoff_hz: np.ndarray, interval_s: np.ndarray) -> np.ndarray:
    """The exponential smoothing factor a in [0, 1) of a first-order low-pass at ``cutoff_hz`` sampled every
    ``interval_s`` seconds."""
    tau_rate = 2.0 * np.pi * cutoff_hz * interval_s
    return tau_rate / (1.0 + tau_rate)


class OneEuroFilter(TemporalFilter):
    """``min_cutoff`` (Hz), ``beta`` (s/unit: cutoff rise per unit/s of speed), ``d_cutoff`` (Hz, for the speed);
    scalars or (D,)."""

    state_names = ("x", "dx")

    def __init__(self, columns: int, min_cutoff: float | np.ndarray, beta: float | np.ndarray, d_cutoff: float | np.ndarray = 1.0,
                 angular: bool | np.ndarray = False) -> None:
        super().__init__(columns, angular)
        shape = (self.columns,)
        self.min_cutoff = np.broadcast_to(np.asarray(min_cutoff, dtype=np.float64), shape).copy()
        self.beta = np.broadcast_to(np.asarray(beta, dtype=np.float64), shape).copy()
        self.d_cutoff = np.broadcast_to(np.asarray(d_cutoff, dtype=np.float64), shape).copy()
        self.x: np.ndarray
        self.dx: np.ndarray

    def _value(self) -> np.ndarray:
        return self.x

    def _predict(self, dt: np.ndarray) -> None:
        """No motion model: the value holds."""

    def _update(self, rows: np.ndarray, z: np.ndarray, observed: np.ndarray, weight: np.ndarray) -> None:
        x, dx = self.x[rows], self.dx[rows]
        interval = np.maximum(self.since_update_s[rows], 1e-9)
        r = self.residual(z, x, observed)
        dx = dx + smoothing_factor(self.d_cutoff, interval) * (r / interval - dx)
        cutoff = self.min_cutoff + self.beta * np.abs(dx)
        gain = smoothing_factor(cutoff, interval) * weight
        self.x[rows] = self.wrap(x + gain * r)
        self.dx[rows] = dx if observed is None else np.where(observed, dx, self.dx[rows])

    def _initialise(self, rows: np.ndarray, z: np.ndarray, fresh: np.ndarray) -> None:
        self.x[rows] = np.where(fresh, z, self.x[rows])
        self.dx[rows] = np.where(fresh, 0.0, self.dx[rows])
