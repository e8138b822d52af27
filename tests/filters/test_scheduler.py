"""Free-flight scheduling: exact strides, staggered phases, new tracks first, adaptive intervals; and predictions
between analyses following the motion model."""

import itertools

import numpy as np
import pytest

from detta_studio.filters import FilterConfig, FreeFlightScheduler, GHGains, SkeletonFilter
from detta_studio.types import JOINT_NAMES, Skeleton


def run(scheduler, lifetimes, frames, rates=None):
    """Analysis frames per track id; ``lifetimes`` id → (first, last) frame."""
    analysed = {track: [] for track in lifetimes}
    for frame in range(frames):
        ids = np.array([t for t, (first, last) in lifetimes.items() if first <= frame <= last], np.int64)
        rate = None if rates is None else np.array([rates[t] for t in ids])
        due = scheduler.select(ids, rate)
        for track in ids[due]:
            analysed[int(track)].append(frame)
    return analysed


@pytest.mark.parametrize("stride", [2, 3, 5])
def test_staggered_tracks_are_analysed_on_their_first_frame_then_exactly_every_stride(stride):
    lifetimes = {i: (0, 59) for i in range(10)} | {10: (7, 40), 11: (7, 59), 12: (23, 59)}
    analysed = run(FreeFlightScheduler(stride, stagger=True), lifetimes, 60)
    for track, frames in analysed.items():
        assert frames[0] == lifetimes[track][0]
        gaps = np.diff(frames)
        assert 1 <= gaps[0] <= stride and np.all(gaps[1:] == stride)
        assert lifetimes[track][1] - frames[-1] < stride
    per_frame = np.bincount(np.concatenate([f for f in analysed.values()]), minlength=60)
    steady = per_frame[24:41]  # all 13 tracks alive, no births
    assert steady.max() - steady.min() <= 1  # about 13 / stride each frame: a flat cost


def test_tracks_born_together_are_dealt_to_phases_in_runs_so_equal_groups_of_two_strides_hold_the_same_tracks():
    for count in range(1, 25):
        groups = {}
        for stride in range(2, 8):
            analysed = run(FreeFlightScheduler(stride), {i: (0, 20) for i in range(count)}, 2 * stride)
            phase_of = {track: frames[1] % stride for track, frames in analysed.items() if len(frames) > 1}
            runs = [phase for phase, _ in itertools.groupby(phase_of[t] for t in sorted(phase_of))]
            assert len(runs) == len(set(runs))  # each phase's tracks are one run of consecutive ids
            groups[stride] = sorted(t for t, phase in phase_of.items() if phase == 1)  # due in frame 1
        for stride in range(3, 8):
            if len(groups[stride]) == len(groups[stride - 1]):
                assert groups[stride] == groups[stride - 1]  # a frame-1 budget that fits both picks the same tracks


def test_without_stagger_every_track_keeps_its_birth_phase():
    lifetimes = {i: (0, 29) for i in range(6)} | {6: (4, 29)}
    analysed = run(FreeFlightScheduler(3, stagger=False), lifetimes, 30)
    for track, frames in analysed.items():
        assert frames == list(range(lifetimes[track][0], 30, 3))


def test_stride_one_analyses_everything_every_frame():
    analysed = run(FreeFlightScheduler(1), {1: (0, 9), 2: (3, 9)}, 10)
    assert analysed == {1: list(range(10)), 2: list(range(3, 10))}


def test_adaptive_analyses_fast_tracks_early_and_still_ones_late():
    lifetimes = {1: (0, 59), 2: (0, 59), 3: (0, 59)}
    analysed = run(FreeFlightScheduler(4, adaptive=True, reference_rate=1.0), lifetimes, 60, rates={1: 5.0, 2: 1.0, 3: 0.1})
    assert np.diff(analysed[1]).tolist() == [2] * (len(analysed[1]) - 1)  # factor 2: every stride / 2
    assert np.diff(analysed[2]).tolist() == [4] * (len(analysed[2]) - 1)  # reference rate: the nominal stride
    assert np.diff(analysed[3]).tolist() == [8] * (len(analysed[3]) - 1)  # factor 0.5: every 2 · stride


def test_predictions_between_analyses_follow_the_constant_velocity_model():
    n = len(JOINT_NAMES)
    fps, stride = 10, 3
    scheduler = FreeFlightScheduler(stride)
    skeletons = SkeletonFilter(FilterConfig(kind="circular-gh", gh=GHGains(body_g=0.9, body_h=0.2, wrist_g=0.9, wrist_h=0.2)))
    speed = np.array([30.0, -12.0])  # px/s, every joint moves with the person
    base = np.arange(2 * n, dtype=float).reshape(n, 2) * 10
    last_update, checked = None, 0
    for frame in range(120):
        t_s = frame / fps
        ids = np.array([1])
        due = scheduler.select(ids)
        observation = Skeleton(ids, (base + speed * t_s)[None], np.ones((1, n)), np.ones((1, n), bool)) if due[0] else None
        out = skeletons.step(ids, round(t_s * 1e9), observation)
        assert out.predicted[0] == (not due[0])
        if due[0]:
            last_update = (t_s, out.joints_px[0].copy(), skeletons.bank.filter.v[0].reshape(n, 2).copy())
        elif frame > 60:
            t0, joints0, velocity0 = last_update
            np.testing.assert_allclose(out.joints_px[0], joints0 + velocity0 * (t_s - t0), atol=1e-9)
            np.testing.assert_allclose(out.joints_px[0], base + speed * t_s, atol=0.05)  # converged: on the line
            checked += 1
    assert checked > 30


def test_bad_strides_are_refused():
    with pytest.raises(ValueError):
        FreeFlightScheduler(0)


def test_a_track_not_eligible_when_due_is_analysed_at_its_next_eligible_frame_then_back_on_phase():
    scheduler = FreeFlightScheduler(3, stagger=False)
    ids = np.array([1])
    frames = []
    for frame in range(16):
        eligible = np.array([frame not in (0, 1, 6)])  # not yet confirmed at birth; lost on frame 6
        if scheduler.select(ids, eligible=eligible)[0]:
            frames.append(frame)
    assert frames == [2, 3, 7, 9, 12, 15]  # first eligible frame; phase frames 3, (6 → 7), 9, 12, 15
