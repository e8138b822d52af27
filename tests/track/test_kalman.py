"""The batched constant-velocity Kalman filter against the textbook full-matrix equations."""

from __future__ import annotations

import numpy as np

from detta_studio.track import kalman


def textbook_step(x, P, dt, accel_std, z=None, meas_std=None):
    """One predict (and update) of a d-dimensional CV filter with full (2d, 2d) matrices."""
    d = len(x) // 2
    eye = np.eye(d)
    F = np.block([[eye, dt * eye], [np.zeros((d, d)), eye]])
    G = np.vstack([dt**2 / 2 * eye, dt * eye])
    Q = accel_std**2 * G @ G.T
    x, P = F @ x, F @ P @ F.T + Q
    if z is not None:
        H = np.hstack([eye, np.zeros((d, d))])
        S = H @ P @ H.T + meas_std**2 * eye
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (z - H @ x)
        P = (np.eye(2 * d) - K @ H) @ P
    return x, P


def full_covariance(row, d):
    pp, pv, vv = row[2 * d :]
    return np.kron(np.array([[pp, pv], [pv, vv]]), np.eye(d))


def test_predict_and_update_match_the_full_matrix_filter():
    rng = np.random.default_rng(3)
    d, n = 4, 5
    positions = rng.uniform(50, 200, (n, d))
    table = kalman.initial_rows(positions, rng.uniform(1, 5, n), rng.uniform(5, 20, n), rng.normal(0, 10, (n, d)))
    reference = [(table[i, : 2 * d].copy(), full_covariance(table[i], d)) for i in range(n)]
    accel = rng.uniform(1, 30, n)
    for step in range(6):
        dt = [0.04, 0.1, 0.5, 0.04, 1.0, 0.2][step]
        measured = np.flatnonzero(rng.random(n) < 0.6)
        z = rng.uniform(50, 200, (len(measured), d))
        meas_std = rng.uniform(1, 4, len(measured))
        kalman.predict(table, dt, accel)
        kalman.update(table, measured, z, meas_std)
        for i in range(n):
            k = np.flatnonzero(measured == i)
            args = (z[k[0]], meas_std[k[0]]) if len(k) else (None, None)
            reference[i] = textbook_step(*reference[i], dt, accel[i], *args)
    for i in range(n):
        np.testing.assert_allclose(table[i, : 2 * d], reference[i][0], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(full_covariance(table[i], d), reference[i][1], rtol=1e-9, atol=1e-9)


def test_zero_dt_changes_nothing_and_works_on_a_column_slice():
    wide = np.zeros((3, 20))
    wide[:, 3:14] = kalman.initial_rows(np.ones((3, 4)), np.ones(3), np.ones(3), np.full((3, 4), 2.0))
    before = wide.copy()
    kalman.predict(wide[:, 3:14], 0.0, np.ones(3))
    np.testing.assert_array_equal(wide, before)
    kalman.predict(wide[:, 3:14], 0.5, np.ones(3))
    np.testing.assert_allclose(wide[:, 3:7], 2.0)  # 1 + 0.5 s × 2 u/s
    assert (wide[:, :3] == 0).all() and (wide[:, 14:] == 0).all()
