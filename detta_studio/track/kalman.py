"""A batched constant-velocity Kalman filter: one row per track, one compiled call per frame for all rows.

Row layout of a filter table ``F`` (N, 2d + 3): ``(p_1 … p_d, v_1 … v_d, P_pp, P_pv, P_vv)`` — d positions in some
unit u (pixels for image boxes, metres on the ground plane), their rates in u/s, and the covariance (below).

Motion model over Δt seconds (the same Δt for all rows, from the frame timestamps): ``p ← p + Δt·v``, ``v ← v``;
process noise is the *piecewise-constant white acceleration* model (an acceleration of standard deviation σₐ, u/s²,
constant over each step): ``Q = σₐ²·[[Δt⁴/4, Δt³/2], [Δt³/2, Δt²]]`` per dimension. (The per-track attribute
filters, :class:`detta_studio.filters.kalman.KalmanCVFilter`, use the *continuous white-noise acceleration* model
instead, ``Q = q·[[Δt³/3, Δt²/2], [Δt²/2, Δt]]`` with a noise density q: the same constant-velocity model, with
the noise stated per step here — a size-scaled σₐ per track — and as a density there, for irregular steps.) Measurement: ``z = p + e``, ``e ~ N(0, σₘ²)`` per
dimension. Predict: ``P ← F P Fᵀ + Q``; update: ``K = P Hᵀ / (H P Hᵀ + σₘ²)``, ``x ← x + K (z − H x)``,
``P ← (I − K H) P``.

All d dimensions of one row share the same σₐ and σₘ (both scale with the tracked person's size), and F, H, Q, R
act on each dimension separately, so every dimension of a row has the same 2×2 covariance
``[[P_pp, P_pv], [P_pv, P_vv]]`` (u², u²/s, u²/s²). Storing it once per row is exact.

The functions are compiled with numba and work in place on the table (which may be a column slice of a larger
one); their cost is a few microseconds for any N up to thousands.
"""

from __future__ import annotations

import numba
import numpy as np


def initial_rows(positions: np.ndarray, position_std: np.ndarray, velocity_std: np.ndarray, velocities: np.ndarray | None = None) -> np.ndarray:
    """(M, 2d + 3) new rows at ``positions`` (M, d) moving at ``velocities`` (M, d) u/s (default 0), with
    uncorrelated initial standard deviations ``position_std`` (M,) u and ``velocity_std`` (M,) u/s."""
    positions = np.asarray(positions, dtype=np.float64)
    m, d = positions.shape
    rows = np.zeros((m, 2 * d + 3))
    rows[:, :d] = positions
    if velocities is not None:
        rows[:, d : 2 * d] = velocities
    rows[:, 2 * d] = np.broadcast_to(np.asarray(position_std, dtype=np.float64), (m,)) ** 2
    rows[:, 2 * d + 2] = np.broadcast_to(np.asarray(velocity_std, dtype=np.float64), (m,)) ** 2
    return rows


@numba.njit(cache=True)
def predict(filters: np.ndarray, dt_s: float, accel_std: np.ndarray) -> None:
    """Advances every row by ``dt_s`` seconds, in place (``dt_s <= 0`` changes nothing); ``accel_std`` (N,) u/s²."""
    if dt_s <= 0:
        return
    d = (filters.shape[1] - 3) // 2
    dt2 = dt_s * dt_s
    for i in range(filters.shape[0]):
        row = filters[i]
        for k in range(d):
            row[k] += dt_s * row[d + k]
        q = accel_std[i] * accel_std[i]
        pp, pv, vv = row[2 * d], row[2 * d + 1], row[2 * d + 2]
        row[2 * d] = pp + 2.0 * dt_s * pv + dt2 * vv + q * dt2 * dt2 / 4.0
        row[2 * d + 1] = pv + dt_s * vv + q * dt2 * dt_s / 2.0
        row[2 * d + 2] = vv + q * dt2


@numba.njit(cache=True)
def update(filters: np.ndarray, rows: np.ndarray, measurements: np.ndarray, meas_std: np.ndarray) -> None:
    """Corrects ``rows`` (M,) int with position measurements (M, d) of standard deviation ``meas_std`` (M,) u."""
    d = (filters.shape[1] - 3) // 2
    for m in range(rows.shape[0]):
        row = filters[rows[m]]
        pp, pv, vv = row[2 * d], row[2 * d + 1], row[2 * d + 2]
        inverse_innovation_var = 1.0 / (pp + meas_std[m] * meas_std[m])
        gain_p = pp * inverse_innovation_var
        gain_v = pv * inverse_innovation_var
        for k in range(d):
            innovation = measurements[m, k] - row[k]
            row[k] += gain_p * innovation
            row[d + k] += gain_v * innovation
        row[2 * d] = pp * (1.0 - gain_p)
        row[2 * d + 1] = pv * (1.0 - gain_p)
        row[2 * d + 2] = vv - gain_v * pv
