"""A batched constant-velocity Kalman filter: one state row per track, one vectorised call per frame for all rows.

State of row i: ``x[i] = (p_1 … p_d, v_1 … v_d)`` — d positions in some unit u (pixels for image boxes, metres on the
ground plane) and their rates in u/s.

Motion model over Δt seconds (the same Δt for all rows, from the frame timestamps): ``p ← p + Δt·v``, ``v ← v``;
process noise is white acceleration of standard deviation σₐ (u/s²): ``Q = σₐ²·[[Δt⁴/4, Δt³/2], [Δt³/2, Δt²]]``
per dimension, the discretised continuous-white-noise model. Measurement: ``z = p + e``, ``e ~ N(0, σₘ²)`` per
dimension.

All d dimensions of one row share the same σₐ and σₘ (both scale with the tracked person's size), and F, H, Q, R
act on each dimension separately, so every dimension of a row has the same 2×2 covariance
``[[P_pp, P_pv], [P_pv, P_vv]]``. Storing it once per row — ``P``: (N, 3) = ``(P_pp, P_pv, P_vv)`` in u², u²/s,
u²/s² — is exact and makes predict and update a handful of element-wise array operations, whatever N.

The functions work in place on ``x`` (N, 2d) and ``P`` (N, 3), which may be views into a larger table.
"""

from __future__ import annotations

import functools

import numpy as np


def initial_covariance(position_std: np.ndarray, velocity_std: np.ndarray) -> np.ndarray:
    """(M, 3) covariance rows for uncorrelated position (M,) u and velocity (M,) u/s standard deviations."""
    position_std = np.asarray(position_std, dtype=np.float64)
    velocity_std = np.broadcast_to(np.asarray(velocity_std, dtype=np.float64), position_std.shape)
    return np.stack([position_std**2, np.zeros_like(position_std), velocity_std**2], axis=1)


@functools.lru_cache(maxsize=64)
def _transition(dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(3, 3) matrix T and (3,) vector n with ``(P_pp, P_pv, P_vv) ← P·T + σₐ²·n`` = ``F P Fᵀ + Q`` over Δt."""
    transition = np.array([[1.0, 0.0, 0.0], [2 * dt_s, 1.0, 0.0], [dt_s * dt_s, dt_s, 1.0]])
    noise = np.array([dt_s**4 / 4, dt_s**3 / 2, dt_s**2])
    return transition, noise


def predict(x: np.ndarray, P: np.ndarray, dt_s: float, accel_std: np.ndarray) -> None:
    """Advances every row by ``dt_s`` seconds, in place (``dt_s <= 0`` changes nothing); ``accel_std`` (N,) u/s²."""
    if dt_s <= 0 or len(x) == 0:
        return
    d = x.shape[1] // 2
    x[:, :d] += dt_s * x[:, d:]
    transition, noise = _transition(float(dt_s))
    P[:] = P @ transition + np.multiply.outer(accel_std * accel_std, noise)


def update(x: np.ndarray, P: np.ndarray, rows: np.ndarray, measurements: np.ndarray, meas_std: np.ndarray) -> None:
    """Corrects rows (M,) int with position measurements (M, d) of standard deviation ``meas_std`` (M,) u, in place."""
    m = len(rows)
    if m == 0:
        return
    d = x.shape[1] // 2
    covariance = P[rows]
    pp, pv = covariance[:, 0], covariance[:, 1]
    inverse_innovation_var = 1.0 / (pp + meas_std * meas_std)
    gain = covariance[:, :2] * inverse_innovation_var[:, None]  # (M, 2): position and velocity gain
    innovation = measurements - x[rows, :d]
    x[rows] += (gain[:, :, None] * innovation[:, None, :]).reshape(m, 2 * d)
    # (I − K H) P: P_pp and P_pv scale by (1 − K_p); P_vv loses K_v·P_pv.
    corrected = covariance * (1.0 - gain[:, :1])
    corrected[:, 2] = covariance[:, 2] - gain[:, 1] * pv
    P[rows] = corrected
