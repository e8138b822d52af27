"""Filters keyed by track id: creation at the first observation, reset on a new id, dropping with the track."""

from dataclasses import replace

import numpy as np
import pytest

from detta_studio.filters import FILTERS, FilterBank, FilterConfig, GHFilter, GHGains, HeadFilter, SkeletonFilter
from detta_studio.types import JOINT_NAMES, HeadOrientation, Skeleton

SECOND = 1_000_000_000


def head(ids, yaw, kappa=None):
    ids = np.asarray(ids)
    return HeadOrientation(ids, yaw, np.ones(len(ids)) if kappa is None else kappa)


def by_id(out):
    """{track id: (value of column 0, valid)} of a BankOutput's live slots."""
    live = out.ids >= 0
    return {int(i): (float(v), bool(ok)) for i, v, ok in zip(out.ids[live], out.values[live, 0], out.valid[live, 0])}


def test_slots_follow_the_tracker_ids_in_any_order():
    bank = FilterBank(GHFilter(1, g=1.0, h=0.0))
    bank.step([1, 2, 3], 0, [1, 2, 3], np.array([[10.0], [20.0], [30.0]]))
    out = bank.step([3, 1, 4], SECOND // 10)  # 2 ended, 4 is new, order changed
    values = by_id(out)
    assert sorted(values) == [1, 3, 4]
    assert values[3] == (30.0, True) and values[1] == (10.0, True) and not values[4][1]
    assert not out.updated.any()
    out = bank.step([3, 1, 4], 2 * SECOND // 10, [4, 1], np.array([[40.0], [11.0]]))
    assert by_id(out) == {1: (11.0, True), 3: (30.0, True), 4: (40.0, True)}
    assert sorted(out.ids[out.updated].tolist()) == [1, 4]
    with pytest.raises(ValueError):
        bank.step([5, 5], SECOND)
    with pytest.raises(ValueError):
        bank.step([3], 0)  # time runs backwards


def test_many_tracks_starting_and_ending_keep_their_own_state():
    rng = np.random.default_rng(3)
    bank = FilterBank(GHFilter(1, g=1.0, h=0.0))
    live, next_id = np.arange(40), 40
    for frame in range(60):
        if frame % 20 == 10:
            live = live[:3]  # most tracks end: the slot table shrinks
        ended = rng.random(len(live)) < 0.2
        live = np.concatenate([live[~ended], np.arange(next_id, next_id + int(rng.integers(0, 12)))])
        next_id = int(live.max()) + 1 if len(live) else next_id
        rng.shuffle(live)
        observed = live[rng.random(len(live)) < 0.7]
        out = bank.step(live, frame * SECOND // 10, observed, observed[:, None] * 1.0)
        values = by_id(out)
        assert sorted(values) == sorted(live.tolist())
        for track, (value, valid) in values.items():
            assert not valid or value == track  # every track only ever saw its own id as value
        assert all(values[int(t)] == (float(t), True) for t in observed)


def test_a_new_id_starts_a_fresh_filter_and_an_ended_track_is_dropped():
    config = FilterConfig(kind="circular-gh", gh=GHGains(head_g=0.5, head_h=0.0))
    filtered = HeadFilter(config)
    for frame in range(5):
        filtered.step([7], frame * SECOND // 10, head([7], [0.0]))
    # an id switch: the same person now carries id 8 and looks elsewhere
    out = filtered.step([8], 5 * SECOND // 10, head([8], [1.0]))
    assert out.track_ids.tolist() == [8]
    assert out.yaw_rad[0] == pytest.approx(1.0)  # fresh: its first observation, nothing of track 7's history
    assert filtered.bank.ids[filtered.bank.ids >= 0].tolist() == [8]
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
        filtered = HeadFilter(FilterConfig(kind=kind, gh=GHGains(head_h=0.0)))
        results[kind] = [filtered.step([1], i * SECOND // 15, head([1], [y])).yaw_rad[0] for i, y in enumerate(yaw)]
    assert FILTERS["gh"].head_as_biternion and not FILTERS["circular-gh"].head_as_biternion
    assert np.rad2deg(np.abs(np.array(results["gh"]) - np.array(results["circular-gh"]))).max() < 0.5
    assert results["circular-gh"][-1] < 0  # crossed ±180° without unwinding through 0


def test_skeleton_filter_skips_invisible_joints_and_weights_by_confidence():
    n = len(JOINT_NAMES)
    joints = np.zeros((1, n, 2))
    visible = np.ones((1, n), bool)
    filtered = SkeletonFilter(FilterConfig(kind="circular-gh", gh=GHGains(body_h=0.0, wrist_h=0.0), joint_confidence_weighted=True))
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


def test_one_slot_table_serves_several_banks_and_a_late_subscriber():
    from detta_studio.filters import FreeFlightScheduler
    from detta_studio.filters.slots import TrackSlots

    slots = TrackSlots()
    first = FilterBank(GHFilter(1, g=1.0, h=0.0), slots=slots)
    first.step([1, 2], 0, [1, 2], np.array([[1.0], [2.0]]))
    second = FilterBank(GHFilter(1, g=1.0, h=0.0), slots=slots)  # joins with tracks already alive
    scheduler = FreeFlightScheduler(2, slots=slots)
    assert scheduler.select(np.array([1, 2, 3])).tolist() == [True, True, True]  # all new to the scheduler
    out_first = first.step([1, 2, 3], SECOND // 10, [3], np.array([[3.0]]))
    out_second = second.step([1, 2, 3], SECOND // 10, [1], np.array([[10.0]]))
    assert by_id(out_first) == {1: (1.0, True), 2: (2.0, True), 3: (3.0, True)}
    assert by_id(out_second)[1] == (10.0, True) and not by_id(out_second)[2][1]  # its own state, shared slots


def test_box_relative_joints_move_with_the_tracked_box_between_observations():
    n = len(JOINT_NAMES)
    filtered = SkeletonFilter(FilterConfig(kind="keep", joint_frame="box"))
    box = np.array([[100.0, 50.0, 40.0, 120.0]])
    joints = np.full((1, n, 2), 0.0) + [120.0, 60.0]  # 10 px below the box top, at its centre line
    filtered.step([3], 0, Skeleton([3], joints, np.ones((1, n)), np.ones((1, n), bool)), box)
    moved = box + [25.0, -5.0, 0.0, 0.0]
    out = filtered.step([3], SECOND // 10, None, moved)  # free-flight: no observation, the tracker moved the box
    assert out.predicted.tolist() == [True]
    np.testing.assert_allclose(out.joints_px[0], joints[0] + [25.0, -5.0])
    image = SkeletonFilter(FilterConfig(kind="keep"))
    image.step([3], 0, Skeleton([3], joints, np.ones((1, n)), np.ones((1, n), bool)))
    np.testing.assert_allclose(image.step([3], SECOND // 10, None).joints_px[0], joints[0])  # the paper's: stays put
    with pytest.raises(ValueError):
        filtered.step([3], SECOND // 5, None)  # box-relative needs the boxes


@pytest.mark.parametrize("kind", ["gh", "circular-gh", "kalman", "one-euro"])
def test_the_head_filter_turning_through_180_degrees_never_jumps(kind):
    filtered = HeadFilter(FilterConfig(kind=kind))
    truth = np.deg2rad(150.0) + np.deg2rad(4.0) * np.arange(40)  # 60°/s at 15 fps, through ±180°
    noisy = truth + np.random.default_rng(4).normal(0, np.deg2rad(4), len(truth))
    estimates = [filtered.step([1], i * SECOND // 15, head([1], [np.angle(np.exp(1j * y))])).yaw_rad[0] for i, y in enumerate(noisy)]
    steps = np.abs(np.angle(np.exp(1j * np.diff(estimates))))
    assert steps.max() < np.deg2rad(15)
    assert np.abs(np.diff(estimates)).max() > np.pi  # the estimate did cross ±180°


def test_head_updates_weighted_by_kappa_only_when_asked():
    config = FilterConfig(kind="circular-gh", gh=GHGains(head_g=1.0, head_h=0.0), kappa_half=3.0)
    for weighted, expected in ((False, 1.0), (True, 1.0 * 1.0 / (1.0 + 3.0))):
        filtered = HeadFilter(replace(config, head_confidence_weighted=weighted))
        filtered.step([1], 0, head([1], [0.0], [5.0]))
        out = filtered.step([1], SECOND // 10, head([1], [1.0], [1.0]))  # kappa 1: weight 1 / (1 + 3)
        assert out.yaw_rad[0] == pytest.approx(expected)
        assert out.confidence[0] == 1.0  # the last observation's kappa
