"""Filters keyed by track id: creation at the first observation, reset on a new id, dropping with the track."""

import numpy as np
import pytest

from detta_studio.filters import FILTERS, FilterBank, FilterConfig, GHFilter, HeadFilter, SkeletonFilter
from detta_studio.types import JOINT_NAMES, HeadOrientation, Skeleton

SECOND = 1_000_000_000


def head(ids, yaw, kappa=None):
    ids = np.asarray(ids)
    return HeadOrientation(ids, yaw, np.ones(len(ids)) if kappa is None else kappa)


def test_rows_follow_the_tracker_ids_in_any_order():
    bank = FilterBank(GHFilter(1, g=1.0, h=0.0))
    bank.step([1, 2, 3], 0, [1, 2, 3], np.array([[10.0], [20.0], [30.0]]))
    out = bank.step([3, 1, 4], SECOND // 10)  # 2 ended, 4 is new, order changed
    assert bank.ids.tolist() == [3, 1, 4]
    assert out.values[:2, 0].tolist() == [30.0, 10.0] and np.isnan(out.values[2, 0])
    assert out.valid[:, 0].tolist() == [True, True, False]
    assert not out.updated.any()
    with pytest.raises(ValueError):
        bank.step([5, 5], SECOND)
    with pytest.raises(ValueError):
        bank.step([3], 0)  # time runs backwards


def test_a_new_id_starts_a_fresh_filter_and_an_ended_track_is_dropped():
    config = FilterConfig(kind="circular-gh", head_g=0.5, head_h=0.0)
    filtered = HeadFilter(config)
    for frame in range(5):
        filtered.step([7], frame * SECOND // 10, head([7], [0.0]))
    # an id switch: the same person now carries id 8 and looks elsewhere
    out = filtered.step([8], 5 * SECOND // 10, head([8], [1.0]))
    assert out.track_ids.tolist() == [8]
    assert out.yaw_rad[0] == pytest.approx(1.0)  # fresh: its first observation, nothing of track 7's history
    assert filtered.bank.ids.tolist() == [8]
    continued = HeadFilter(config)
    for frame in range(5):
        continued.step([7], frame * SECOND // 10, head([7], [0.0]))
    assert continued.step([7], 5 * SECOND // 10, head([7], [1.0])).yaw_rad[0] == pytest.approx(0.5)


def test_tracks_without_an_observation_yet_have_no_estimate_and_predictions_are_flagged():
    filtered = HeadFilter(FilterConfig())
    out = filtered.step([1, 2], 0, head([1], [0.3]))
    assert out.track_ids.tolist() == [1] and out.predicted.tolist() == [False]
    out = filtered.step([1, 2], SECOND // 10, None)
    assert out.track_ids.tolist() == [1] and out.predicted.tolist() == [True]
    out = filtered.step([1, 2], 2 * SECOND, None)  # longer than max_prediction_s without an observation
    assert len(out) == 0


def test_biternion_and_circular_forms_agree_on_small_turns_and_both_wrap():
    yaw = np.deg2rad([170.0, 178.0, -175.0, -168.0])
    results = {}
    for kind in ("gh", "circular-gh"):
        filtered = HeadFilter(FilterConfig(kind=kind, head_h=0.0))
        results[kind] = [filtered.step([1], i * SECOND // 15, head([1], [y])).yaw_rad[0] for i, y in enumerate(yaw)]
    assert FILTERS["gh"].head_as_biternion and not FILTERS["circular-gh"].head_as_biternion
    assert np.rad2deg(np.abs(np.array(results["gh"]) - np.array(results["circular-gh"]))).max() < 0.5
    assert results["circular-gh"][-1] < 0  # crossed ±180° without unwinding through 0


def test_skeleton_filter_skips_invisible_joints_and_weights_by_confidence():
    n = len(JOINT_NAMES)
    joints = np.zeros((1, n, 2))
    visible = np.ones((1, n), bool)
    filtered = SkeletonFilter(FilterConfig(kind="circular-gh", body_h=0.0, wrist_h=0.0, confidence_weighted=True))
    filtered.step([4], 0, Skeleton([4], joints, np.ones((1, n)), visible))
    moved = joints + 10.0
    visible[0, 0] = False  # head joint missed by the module
    confidence = np.full((1, n), 0.5)
    out = filtered.step([4], SECOND // 10, Skeleton([4], moved, confidence, visible))
    assert out.joints_px[0, 0].tolist() == [0.0, 0.0]  # not observed: prediction (v = 0)
    assert out.joints_px[0, 1, 0] == pytest.approx(0.9 * 0.5 * 10)  # body g = 0.9, weighted by 0.5
    assert out.joints_px[0, 6, 0] == pytest.approx(0.5 * 0.5 * 10)  # wrist g = 0.5
    assert out.confidence[0, 1] == 0.5 and out.confidence[0, 0] == 1.0  # the last observation's confidence
    assert out.visible.all()


@pytest.mark.parametrize("kind", list(FILTERS))
def test_every_filter_kind_runs_on_both_attributes(kind):
    config = FilterConfig(kind=kind)
    n = len(JOINT_NAMES)
    heads, skeletons = HeadFilter(config), SkeletonFilter(config)
    for frame in range(4):
        t = frame * SECOND // 15
        ids = [1, 2]
        observed_heads = heads.step(ids, t, head(ids, [0.1 * frame, -0.1 * frame]))
        observed_skeletons = skeletons.step(ids, t, Skeleton(ids, np.full((2, n, 2), float(frame)), np.ones((2, n)), np.ones((2, n), bool)))
    assert observed_heads.track_ids.tolist() == [1, 2] and np.isfinite(observed_heads.yaw_rad).all()
    assert observed_skeletons.joints_px.shape == (2, n, 2) and np.isfinite(observed_skeletons.joints_px).all()
    with pytest.raises(ValueError):
        FilterConfig(kind="median")
