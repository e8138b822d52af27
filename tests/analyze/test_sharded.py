"""ShardedModule: a module's tracks split among instances side by side give exactly one instance's records."""

import threading

import cv2
import numpy as np
import pytest

from detta_studio.analyze import make_head_module, make_skeleton_module
from detta_studio.analyze.sharded import ShardedModule, join_records
from detta_studio.errors import DettaError
from detta_studio.recording.motchallenge import read_ground_truth
from detta_studio.types import Frame, HeadOrientation, Tracks, TrackState


def _tud_frame(tud_campus, index):
    """A TUD-Campus frame and its ground-truth boxes as confirmed tracks."""
    truth = read_ground_truth(tud_campus / "gt" / "gt.txt")[index]
    image = cv2.imread(str(tud_campus / "img1" / f"{index + 1:06d}.jpg"))[:, :, ::-1].copy()
    boxes = truth.tracks.boxes
    n = len(boxes)
    tracks = Tracks(np.arange(10, 10 + n), boxes, np.zeros(n, np.int64), np.full(n, TrackState.CONFIRMED, np.int8))
    return Frame(0, index, image), tracks


def _same(one, other):
    return all(np.array_equal(getattr(one, name), getattr(other, name))
               for name in one.__dataclass_fields__)


MODULES = {
    "biternion": lambda options: make_head_module("biternion", {"threads": 1} | options),
    "blazepose": lambda options: make_skeleton_module("blazepose", options),
    "mediapipe": lambda options: make_skeleton_module("mediapipe", options),
    "tinypose": lambda options: make_skeleton_module("tinypose", options),
}


@pytest.mark.parametrize("name", sorted(MODULES))
def test_instances_side_by_side_give_exactly_what_one_instance_gives(name, tud_campus):
    make = MODULES[name]
    frame, tracks = _tud_frame(tud_campus, 30)
    # one box outside the image: skipped by every instance alike, its reason kept
    tracks = Tracks(np.append(tracks.ids, 99), np.vstack([tracks.boxes, [-500.0, -500.0, 20.0, 40.0]]),
                    np.zeros(len(tracks) + 1, np.int64), np.full(len(tracks) + 1, TrackState.CONFIRMED, np.int8))
    assert len(tracks) >= 6
    single = make({})
    sharded = ShardedModule([make({}) for _ in range(3)])
    for rows in (np.arange(1), np.arange(2), np.arange(len(tracks))):  # one group, two, three
        subset = tracks.take(rows)
        alone, beside = single.analyze(frame, subset), sharded.analyze(frame, subset)
        assert len(alone) > 0 and _same(alone, beside), rows
        assert sharded.last_skipped == single.last_skipped
    assert 99 in sharded.last_skipped  # the last call: all tracks
    assert sharded.cost.calls == 3 and sharded.cost.crops == single.cost.crops
    assert sharded.name == single.name and sharded.attribute == single.attribute
    assert [replica.cost.calls for replica in sharded.replicas] == [3, 2, 1]  # the first group stays in the caller


class Replica:
    """A head module that records its thread and fails on a chosen track."""

    attribute, name = "head", "head.test"

    def __init__(self, fail_on=None):
        from detta_studio.analyze import AnalysisCost

        self.cost, self.last_skipped, self.fail_on, self.threads = AnalysisCost(), {}, fail_on, set()

    def analyze(self, frame, tracks):
        self.threads.add(threading.current_thread().name)
        if self.fail_on is not None and self.fail_on in tracks.ids:
            raise DettaError(f"replica failed on track {self.fail_on}")
        self.cost.add(0.0, len(tracks))
        return HeadOrientation(tracks.ids, tracks.ids * 0.1, np.ones(len(tracks)))


def _tracks(n):
    return Tracks(np.arange(n), np.tile([0.0, 0.0, 10.0, 20.0], (n, 1)), np.zeros(n, np.int64),
                  np.full(n, TrackState.CONFIRMED, np.int8))


def test_groups_are_contiguous_joined_in_order_and_run_beside_the_caller():
    replicas = [Replica(), Replica()]
    sharded = ShardedModule(replicas)
    record = sharded.analyze(Frame(0, 0, np.zeros((4, 4, 3), np.uint8)), _tracks(5))
    assert record.track_ids.tolist() == [0, 1, 2, 3, 4] and np.allclose(record.yaw_rad, np.arange(5) * 0.1)
    assert [replica.cost.last_crops for replica in replicas] == [3, 2] and sharded.cost.last_crops == 5
    assert replicas[0].threads == {threading.current_thread().name} and replicas[1].threads != replicas[0].threads
    sharded.close()


def test_an_error_in_a_group_reaches_the_caller_after_every_group_ended():
    sharded = ShardedModule([Replica(), Replica(fail_on=4)])
    with pytest.raises(DettaError, match="replica failed on track 4"):
        sharded.analyze(Frame(0, 0, np.zeros((4, 4, 3), np.uint8)), _tracks(6))
    sharded = ShardedModule([Replica(fail_on=0), Replica()])  # the caller's own group fails: the other one still ends
    with pytest.raises(DettaError, match="replica failed on track 0"):
        sharded.analyze(Frame(0, 0, np.zeros((4, 4, 3), np.uint8)), _tracks(6))
    assert sharded.replicas[1].cost.last_crops == 3
    with pytest.raises(DettaError, match="instances of one module"):
        ShardedModule([])


def test_join_records_keeps_every_field_in_order():
    one = HeadOrientation(np.array([1, 2]), np.array([0.1, 0.2]), np.array([3.0, 4.0]), np.array([False, True]))
    two = HeadOrientation(np.array([7]), np.array([0.7]), np.array([5.0]))
    joined = join_records([one, HeadOrientation.empty(), two])
    assert joined.track_ids.tolist() == [1, 2, 7] and joined.predicted.tolist() == [False, True, False]
    assert joined.confidence.tolist() == [3.0, 4.0, 5.0] and join_records([two]) is two
