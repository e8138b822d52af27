"""The g-h (alpha-beta) filter of the DetTA paper, batched, with its circular form for angles.

State per cell: value ``x`` and velocity ``v`` (units per second). With an observation ``z`` after ``dt`` seconds
(the paper's equations 1-3)::

    x~ = x + v·dt                 predict
    r  = z − x~                   residual (wrapped to (-pi, pi] for angular columns: the circular form)
    x  = x~ + g·r
    v  = v + h·r / T

``T`` is the time since the cell's previous observation. At stride 1 it is ``dt``, exactly the paper's filter;
in free-flight (observations every s-th frame) the residual built up over all s frames, so it is divided by the
whole interval — dividing by one frame's dt would inflate the velocity s times. Between observations the filter
only predicts (``x += v·dt``). A confidence-weighted update scales both gains by the weight w in [0, 1].
``g = 1, h = 0`` is the "keep" baseline: hold the last observation.

The first observation of a cell sets ``x = z, v = 0``.

Example (a sequence of one scalar at 10 Hz; the annotation tool uses this to interpolate keyframes)::

    f = GHFilter(columns=1, g=0.5, h=0.02)
    f.add_rows(1)
    for z in [0.0, 1.0, 2.0]:
        f.predict(0.1)
        f.update(np.array([0]), np.array([[z]]), np.array([[True]]))
    f.value  # (1, 1)
"""

from __future__ import annotations

import numpy as np

from detta_studio.filters.base import TemporalFilter


class GHFilter(TemporalFilter):
    """Batched g-h filter. ``g``, ``h``: scalars or (D,) per column (dimensionless, in [0, 1] for g; h >= 0).
    ``angular``: which columns are angles (circular form)."""

    state_names = ("x", "v")

    def __init__(self, columns: int, g: float | np.ndarray, h: float | np.ndarray, angular: bool | np.ndarray = False) -> None:
        super().__init__(columns, angular)
        self.g = np.broadcast_to(np.asarray(g, dtype=np.float64), (self.columns,)).copy()
        self.h = np.broadcast_to(np.asarray(h, dtype=np.float64), (self.columns,)).copy()
        self.x: np.ndarray
        self.v: np.ndarray

    def _value(self) -> np.ndarray:
        return self.x

    def _predict(self, dt: np.ndarray) -> None:
        self.x = self.wrap(self.x + self.v * dt)

    def _update(self, rows, z, observed, weight) -> None:
        r = self.residual(z, self.x[rows], observed)
        interval = self.since_update_s[rows]
        rate = np.divide(r, interval, out=np.zeros_like(r), where=interval > 0)
        self.x[rows] += (self.g * weight) * r
        self.v[rows] += (self.h * weight) * rate
        if self._has_angles:
            self.x[rows] = self.wrap(self.x[rows])

    def _initialise(self, rows: np.ndarray, z: np.ndarray, fresh: np.ndarray) -> None:
        self.x[rows] = np.where(fresh, z, self.x[rows])
        self.v[rows] = np.where(fresh, 0.0, self.v[rows])
