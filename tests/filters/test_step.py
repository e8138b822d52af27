"""The one analysis step (schedule → observe → filter) and the pluggable scheduler behind it."""

import numpy as np
import pytest

from detta_studio.filters import AnalysisStep, FilterConfig, FreeFlightScheduler, ScheduleConfig
from detta_studio.filters.slots import TrackSlots
from detta_studio.types import JOINT_NAMES, HeadOrientation, Skeleton


class OldestFirst:
    """A scheduler that is not the free-flight one: analyses the ``budget`` longest-waiting tracks each frame."""

    uses_motion = False

    def __init__(self, budget: int) -> None:
        self.budget = budget
        self.waiting: dict[int, int] = {}

    def select(self, track_ids, motion_rate=None, eligible=None):
        self.waiting = {int(i): self.waiting.get(int(i), 10**6) + 1 for i in track_ids}
        order = sorted(range(len(track_ids)), key=lambda row: -self.waiting[int(track_ids[row])])
        due = np.zeros(len(track_ids), bool)
        due[order[: self.budget]] = True
        for row in np.flatnonzero(due):
            self.waiting[int(track_ids[row])] = 0
        return due


def yaw_of(ids: np.ndarray, frame: int) -> HeadOrientation:
    return HeadOrientation(ids, 0.1 * ids + 0.01 * frame, np.ones(len(ids)))


def test_a_custom_scheduler_drops_in_and_only_its_choices_are_observed():
    slots = TrackSlots()
    step = AnalysisStep.build("head", FilterConfig(), slots=slots, schedulers=lambda attribute, table: OldestFirst(2))
    ids = np.arange(5)
    analysed = []
    for frame in range(10):
        result = step.step(ids, None, frame * 100_000_000, lambda due: yaw_of(ids[due], frame))
        analysed.append(sorted(result.raw.track_ids.tolist()))
        assert sorted(result.filtered.track_ids.tolist()) == sorted(set(sum(analysed, [])))
        predicted = dict(zip(result.filtered.track_ids.tolist(), result.filtered.predicted.tolist()))
        assert all(predicted[t] == (t not in analysed[-1]) for t in predicted)
    assert all(len(a) == 2 for a in analysed)
    assert analysed[:3] == [[0, 1], [2, 3], [0, 4]]  # round-robin by waiting time


def test_head_and_skeleton_steps_share_one_signature_and_one_slot_table():
    slots = TrackSlots()
    config = ScheduleConfig(head_stride=2, skeleton_stride=3)
    head = AnalysisStep.build("head", FilterConfig(), config, slots)
    skeleton = AnalysisStep.build("skeleton", FilterConfig(joint_frame="box"), config, slots)
    assert isinstance(head.scheduler, FreeFlightScheduler) and head.scheduler.stride == 2 and skeleton.scheduler.stride == 3
    n = len(JOINT_NAMES)
    ids = np.array([4, 9])
    boxes = np.array([[0.0, 0.0, 50.0, 100.0], [100.0, 0.0, 50.0, 100.0]])
    counts = {"head": 0, "skeleton": 0}
    for frame in range(12):
        t = frame * 50_000_000
        for name, step, observe in (
                ("head", head, lambda due: yaw_of(ids[due], frame)),
                ("skeleton", skeleton, lambda due: Skeleton(ids[due], np.full((int(due.sum()), n, 2), 20.0), np.ones((int(due.sum()), n)),
                                                            np.ones((int(due.sum()), n), bool)))):
            result = step.step(ids, boxes, t, observe)
            counts[name] += int(result.due.sum())
            assert len(result.filtered) == 2
    assert abs(counts["head"] - 2 * 12 / 2) <= 1 and abs(counts["skeleton"] - 2 * 12 / 3) <= 1  # + the birth frame
    assert slots.ids[slots.ids >= 0].tolist() == [4, 9]


def test_nothing_due_gives_an_empty_record_without_calling_the_analysis():
    step = AnalysisStep.build("skeleton", FilterConfig(), ScheduleConfig(skeleton_stride=3, stagger=False))
    ids = np.array([1])
    calls = []

    def analyse(due):
        calls.append(int(due.sum()))
        return Skeleton.empty()

    for frame in range(6):
        result = step.step(ids, None, frame, analyse)
        assert isinstance(result.raw, Skeleton)
    assert calls == [1, 1]  # frames 0 and 3


def test_ineligible_tracks_wait():
    step = AnalysisStep.build("head", FilterConfig())
    due = step.select(np.array([1, 2]), None, np.array([True, False]))
    assert due.tolist() == [True, False]


def test_adaptive_skeleton_rates_are_in_box_heights():
    step = AnalysisStep.build("skeleton", FilterConfig(), ScheduleConfig(adaptive=True))
    assert step.scheduler.uses_motion and step.filter.bank.track_motion
    n = len(JOINT_NAMES)
    ids = np.array([1])
    for frame, x in enumerate((0.0, 10.0, 20.0)):  # a still track (no rate yet) waits 2 frames at stride 1
        step.step(ids, np.array([[0, 0, 50, 200.0]]), frame * 1_000_000_000,
                  lambda due: Skeleton(ids, np.full((1, n, 2), x), np.ones((1, n)), np.ones((1, n), bool)))
    speed = np.hypot(10.0, 10.0)  # px/s: every joint moved 10 px in x and in y per second
    assert step.filter.motion_rate(ids)[0] == pytest.approx(speed)
    assert step.filter.motion_rate(ids, np.array([[0, 0, 50, 200.0]]))[0] == pytest.approx(speed / 200.0)
