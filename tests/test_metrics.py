"""PCKh, pixel offset, PCO and angular error against hand-computed cases."""

import numpy as np
import pytest

from detta_studio.metrics import OrientationAccumulator, SkeletonAccumulator, angular_error_rad, match_by_iou


def test_pckh_counts_hits_within_half_the_head_size():
    truth = np.zeros((1, 8, 2))
    predicted = truth.copy()
    predicted[0, :, 0] = [0, 4, 5, 6, 0, 0, 0, 0]  # head size 10 → threshold 5 px
    visible = np.ones((1, 8), bool)
    visible[0, 7] = False  # right wrist not visible: not counted
    valid = np.ones((1, 8), bool)
    valid[0, 6] = False  # left wrist not predicted: a miss
    accumulator = SkeletonAccumulator()
    accumulator.add(predicted, valid, truth, visible, [10.0])
    result = accumulator.result()
    assert result["pckh"]["head_neck"] == 100.0
    assert result["pckh"]["shoulders"] == 50.0  # 5 px is in, 6 px is out
    assert result["pckh"]["wrists"] == 0.0  # one counted joint, missing
    assert result["pckh"]["mean"] == pytest.approx(100 * 5 / 7)
    assert result["n"] == 7
    assert result["offset_px"] == pytest.approx((0 + 4 + 5 + 6 + 0 + 0) / 6)
    assert result["offset_px_per_group"]["shoulders"] == pytest.approx(5.5)
    assert result["offset_px_per_group"]["wrists"] is None  # the only counted wrist has no prediction


def test_people_without_head_size_are_left_out():
    accumulator = SkeletonAccumulator()
    accumulator.add(np.zeros((1, 8, 2)), np.ones((1, 8), bool), np.zeros((1, 8, 2)), np.ones((1, 8), bool), [np.nan])
    assert accumulator.result()["n"] == 0 and accumulator.result()["pckh"]["mean"] is None


def test_pco_and_mean_angular_error_wrap_around():
    accumulator = OrientationAccumulator()
    truth = np.deg2rad([179.0, 0.0, 90.0, 10.0])
    predicted = np.deg2rad([-179.0, 45.0, -90.0, np.nan])  # errors 2°, 45°, 180°, miss (180°)
    accumulator.add(predicted, truth)
    result = accumulator.result()
    assert result["n"] == 4
    assert result["pco"] == 50.0
    assert result["mae_deg"] == pytest.approx((2 + 45 + 180 + 180) / 4)
    assert angular_error_rad(np.pi, -np.pi) == pytest.approx(0.0)


def test_match_by_iou_is_one_to_one_and_thresholded():
    truth = np.array([[0, 0, 10, 10], [100, 100, 10, 10]], float)
    predicted = np.array([[101, 101, 10, 10], [1, 0, 10, 10], [300, 300, 5, 5]], float)
    rows, cols = match_by_iou(predicted, truth)
    assert sorted(zip(rows.tolist(), cols.tolist())) == [(0, 1), (1, 0)]
