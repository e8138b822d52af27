"""Filling the frames between keyframes."""

from __future__ import annotations

import numpy as np
import pytest

from annotator.interpolate import fill
from annotator.model import Annotation

TIMES = np.arange(10) * 0.1


def joints(dx: float, codes=(2,) * 8):
    return tuple((10.0 + dx + i, 20.0 + i, c) for i, c in enumerate(codes))


def test_linear_fill_follows_time_not_frame_count():
    times = np.array([0.0, 0.1, 0.2, 0.6, 1.0])  # uneven frame times
    rows = [Annotation(0, 1, (0.0, 0.0, 10.0, 10.0)), Annotation(4, 1, (100.0, 0.0, 10.0, 10.0))]
    filled = fill(rows, "linear", times)
    assert [r.frame for r in filled] == [1, 2, 3]
    assert [r.box[0] for r in filled] == pytest.approx([10.0, 20.0, 60.0])
    assert all(not r.keyframe and r.source == "interpolated" for r in filled)


def test_yaw_takes_the_short_way_and_attributes_need_both_ends():
    rows = [
        Annotation(0, 1, (0, 0, 10, 10), head_yaw_deg=150.0, joints=joints(0)),
        Annotation(3, 1, (0, 0, 10, 10), head_yaw_deg=-150.0, joints=joints(30, (2, 1, 2, 2, 0, 2, 2, 2))),
        Annotation(6, 1, (0, 0, 10, 10)),
        Annotation(5, 1, (0, 0, 10, 10), keyframe=False),  # not a keyframe: ignored
    ]
    filled = {r.frame: r for r in fill(rows, "linear", TIMES)}
    assert sorted(filled) == [1, 2, 4, 5]
    assert filled[1].head_yaw_deg == pytest.approx(170.0) and filled[2].head_yaw_deg == pytest.approx(-170.0)
    assert [j[2] for j in filled[1].joints] == [2, 1, 2, 2, 0, 2, 2, 2]
    assert filled[1].joints[0][0] == pytest.approx(20.0) and filled[1].joints[4] == (0.0, 0.0, 0)
    assert filled[4].head_yaw_deg is None and filled[4].joints is None  # frame 6 has neither


def test_fill_within_a_range_only():
    rows = [Annotation(f, 2, (f * 10.0, 0, 10, 10)) for f in (0, 4, 8)]
    assert [r.frame for r in fill(rows, "linear", TIMES, first=4, last=9)] == [5, 6, 7]
    with pytest.raises(ValueError, match="interpolation method"):
        fill(rows, "spline", TIMES)


def test_gh_without_velocity_learning_is_linear_and_with_it_stays_on_the_keyframes():
    from annotator.interpolate import ANGULAR, COLUMNS, gh, linear

    key_times = np.array([0.0, 0.4, 0.8, 1.2])
    generator = np.random.default_rng(0)
    key_values = generator.uniform(0, 100, (4, COLUMNS))
    key_values[:, 4] = [3.0, -3.0, 2.9, -2.9]  # yaw crossing ±pi back and forth
    times = np.array([0.1, 0.2, 0.5, 1.0, 1.1])
    np.testing.assert_allclose(gh(key_times, key_values, ANGULAR, times, h=np.zeros(COLUMNS)),
                               linear(key_times, key_values, ANGULAR, times), atol=1e-9)
    # Next to a keyframe the fill is next to the keyframe (g = 1: the filter passes through keyframes).
    near = gh(key_times, key_values, ANGULAR, np.array([0.401, 0.799]))
    np.testing.assert_allclose(near[0, :4], key_values[1, :4], atol=0.5)
    np.testing.assert_allclose(near[1, :4], key_values[2, :4], atol=0.5)
    assert np.all(np.abs(near[:, 4]) > 2.8)  # yaw stays near ±pi: no swing through 0


def test_gh_learns_a_constant_velocity():
    times = np.arange(30) * 0.1
    rows = [Annotation(f, 1, (10.0 * f, 0.0, 10.0, 10.0)) for f in range(0, 30, 5)]
    errors = {r.frame: r.box[0] - 10.0 * r.frame for r in fill(rows, "gh", times)}
    assert sorted(errors) == [f for f in range(1, 25) if f % 5]
    # Each pass starts with no velocity at the track's first (or last) keyframe and learns it keyframe by keyframe:
    # the middle gap, where both passes know the speed from two gaps back, is on the line; the end gaps lag.
    assert max(abs(errors[f]) for f in (11, 12, 13, 14)) < 1e-6
    assert errors[2] < -1.0 < 1.0 < errors[22]
