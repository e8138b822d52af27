"""The annotation record: its checks and its conversion to and from ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from annotator.model import Annotation, check, from_ground_truth, ground_truth, head_size_px, normalise


def joints(codes):
    return tuple((10.0 + i, 20.0 + i, c) for i, c in enumerate(codes))


def test_check_and_ground_truth_round_trip():
    row = Annotation(2, 5, (300.0, 10.0, 40.0, 80.0), head_yaw_deg=-45.0, joints=joints((2, 2, 1, 2, 2, 0, 2, 2)))
    assert check(row, 320, 240, 10) == []
    assert [str(p) for p in check(Annotation(2, 5, (330.0, 0, 10, 10)), 320, 240, 10)] == [
        "box: box [330.0, 0, 10, 10] lies outside the 320x240 image"]
    assert check(Annotation(2, 5, (0, 0, 10, 10), head_yaw_deg=math.nan), 320, 240, 10)[0].loc == ("head_yaw_deg",)
    truth = ground_truth([row, Annotation(2, 1, (0.0, 0.0, 5.0, 5.0), ignore=True)])
    assert truth.tracks.ids.tolist() == [1, 5] and truth.ignore.tolist() == [True, False]
    assert truth.head.yaw_rad == pytest.approx([-math.pi / 4])
    assert truth.skeleton.visible[0].tolist() == [True, True, False, True, True, False, True, True]
    assert np.isnan(truth.skeleton.joints_px[0, 5]).all()
    assert truth.head_size_px[0] == pytest.approx(head_size_px(row.joints)) == pytest.approx(1.65 * math.sqrt(2))
    back = {r.track_id: r for r in from_ground_truth(2, truth, (320, 240))}
    assert back[5].joints == normalise(row).joints and back[5].head_yaw_deg == pytest.approx(-45.0)
    assert back[1].ignore and back[1].joints is None and back[1].head_yaw_deg is None


def test_normal_form():
    row = normalise(Annotation(0, 1, (0, 0, 5, 5), head_yaw_deg=-180.0, joints=joints((0,) * 8)))
    assert row.head_yaw_deg == 180.0 and row.joints is None
    assert math.isnan(head_size_px(joints((0, 2, 2, 2, 2, 2, 2, 2))))
