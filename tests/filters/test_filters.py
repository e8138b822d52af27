"""The batched filters against hand-computed sequences and textbook forms."""

import numpy as np
import pytest

from detta_studio.filters import GHFilter, KalmanCVFilter, OneEuroFilter, filter_sequence
from detta_studio.geometry import wrap_angle


def test_gh_follows_the_papers_equations_on_a_hand_computed_sequence():
    # g = 0.5, h = 0.2, dt = 0.1 s, z = 1, 2, 4, 4:
    # t0: x = 1, v = 0 (first observation)
    # t1: x~ = 1,    r = 1,    x = 1.5,   v = 0 + 0.2·1/0.1 = 2
    # t2: x~ = 1.7,  r = 2.3,  x = 2.85,  v = 2 + 0.2·2.3/0.1 = 6.6
    # t3: x~ = 3.51, r = 0.49, x = 3.755, v = 6.6 + 0.2·0.49/0.1 = 7.58
    f = GHFilter(1, g=0.5, h=0.2)
    f.add_rows(1)
    xs = []
    for step, z in enumerate([1.0, 2.0, 4.0, 4.0]):
        f.predict(0.0 if step == 0 else 0.1)
        f.update(np.array([0]), np.array([[z]]), np.array([[True]]))
        xs.append(f.value[0, 0])
    assert xs == pytest.approx([1.0, 1.5, 2.85, 3.755])
    assert f.v[0, 0] == pytest.approx(7.58)
    # Free-flight: two predictions, x += v·dt; then an observation 0.3 s after the last one:
    # x~ = 3.755 + 7.58·0.3 = 6.029, r = -1.029, x = 5.5145, v = 7.58 + 0.2·(-1.029)/0.3 = 6.894
    f.predict(0.1)
    assert f.value[0, 0] == pytest.approx(4.513)
    f.predict(0.1)
    assert f.value[0, 0] == pytest.approx(5.271)
    f.predict(0.1)
    f.update(np.array([0]), np.array([[5.0]]), np.array([[True]]))
    assert f.value[0, 0] == pytest.approx(5.5145)
    assert f.v[0, 0] == pytest.approx(6.894)


def test_gh_rows_and_columns_are_independent_and_masked_cells_only_predict():
    f = GHFilter(2, g=[0.5, 1.0], h=[0.0, 0.0])
    f.add_rows(3)
    f.update(np.array([0, 2]), np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([[True, True], [True, False]]))
    assert np.isnan(f.value[1]).all() and np.isnan(f.value[2, 1])
    f.predict(0.1)
    f.update(np.array([0, 2]), np.array([[3.0, 5.0], [5.0, 6.0]]), np.array([[True, True], [False, True]]))
    assert f.value[0].tolist() == pytest.approx([2.0, 5.0])  # g = 0.5 halfway; g = 1 jumps to z
    assert f.value[2].tolist() == pytest.approx([3.0, 6.0])  # not observed: unchanged; first observation: z


def test_confidence_weight_scales_the_gain():
    f = GHFilter(1, g=0.8, h=0.0)
    f.add_rows(2)
    f.update(np.array([0, 1]), np.zeros((2, 1)), np.ones((2, 1), bool))
    f.predict(0.1)
    f.update(np.array([0, 1]), np.ones((2, 1)), np.ones((2, 1), bool), weight=np.array([[1.0], [0.25]]))
    assert f.value[:, 0].tolist() == pytest.approx([0.8, 0.2])


@pytest.mark.parametrize("make", [
    lambda: GHFilter(1, 0.5, 0.02, angular=True),
    lambda: KalmanCVFilter(1, q=4.0, r=0.05, initial_velocity_var=1.0, angular=True),
    lambda: OneEuroFilter(1, min_cutoff=1.0, beta=0.5, angular=True),
])
def test_a_head_turning_through_180_degrees_never_jumps(make):
    times = np.arange(60) / 15.0
    truth = wrap_angle(np.deg2rad(120.0) + np.deg2rad(60.0) * times)  # 60°/s through ±180°
    noisy = wrap_angle(truth + np.random.default_rng(0).normal(0, np.deg2rad(5), len(truth)))
    estimate = filter_sequence(make(), times, noisy[:, None])[:, 0]
    assert np.all(np.abs(estimate) <= np.pi)
    steps = np.abs(wrap_angle(np.diff(estimate)))
    assert steps.max() < np.deg2rad(15)  # never the 360° jump a linear filter makes at ±180°
    assert np.abs(np.diff(estimate)).max() > np.pi  # it did cross the ±180° line
    assert np.rad2deg(np.abs(wrap_angle(estimate - truth))[10:]).mean() < 10


def test_kalman_matches_the_matrix_form():
    q, r, p_v = 3.0, 0.5, 2.0
    f = KalmanCVFilter(1, q=q, r=r, initial_velocity_var=p_v)
    f.add_rows(1)
    rng = np.random.default_rng(1)
    zs = np.cumsum(rng.normal(0, 1, 20))
    dts = rng.uniform(0.02, 0.2, 20)
    x, P = np.array([zs[0], 0.0]), np.diag([r, p_v])
    f.update(np.array([0]), np.array([[zs[0]]]), np.array([[True]]))
    for z, dt in zip(zs[1:], dts[1:]):
        F = np.array([[1.0, dt], [0.0, 1.0]])
        Q = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        x, P = F @ x, F @ P @ F.T + Q
        H = np.array([[1.0, 0.0]])
        K = P @ H.T / (H @ P @ H.T + r)
        x, P = x + (K * (z - x[0])).ravel(), (np.eye(2) - K @ H) @ P
        f.predict(dt)
        f.update(np.array([0]), np.array([[z]]), np.array([[True]]))
        assert f.value[0, 0] == pytest.approx(x[0]) and f.v[0, 0] == pytest.approx(x[1])
        assert [f.p00[0, 0], f.p01[0, 0], f.p11[0, 0]] == pytest.approx([P[0, 0], P[0, 1], P[1, 1]])


def test_one_euro_smooths_more_when_still_than_when_moving():
    times = np.arange(100) / 30.0
    noise = np.random.default_rng(2).normal(0, 1.0, 100)
    still = filter_sequence(OneEuroFilter(1, 1.0, 0.05), times, noise[:, None])[:, 0]
    assert still[20:].std() < 0.5 * noise[20:].std()
    ramp = 100.0 * times  # 100 units/s
    moving = filter_sequence(OneEuroFilter(1, 1.0, 0.05), times, (ramp + noise)[:, None])[:, 0]
    lag = np.abs(moving - ramp)[20:].mean()
    slow = filter_sequence(OneEuroFilter(1, 1.0, 0.0), times, (ramp + noise)[:, None])[:, 0]
    assert lag < 0.5 * np.abs(slow - ramp)[20:].mean()  # beta raises the cutoff with speed: less lag


def test_filter_sequence_predicts_the_gaps_with_the_motion_model():
    times = np.arange(8) * 0.5
    values = np.array([0.0, 1.0, 2.0, 3.0, np.nan, np.nan, 6.0, np.nan])[:, None]
    estimate = filter_sequence(GHFilter(1, g=1.0, h=1.0), times, values)[:, 0]
    # g = h = 1 reproduces each observation and its slope (2 units/s): the gaps are the straight line
    assert estimate.tolist() == pytest.approx([0, 1, 2, 3, 4, 5, 6, 7])
