"""ShardedModule: a module's tracks split among instances side by side give exactly one instance's records."""

import threading

import numpy as np
import pytest

from detta_studio.analyze import make_head_module, make_skeleton_module
from detta_studio.analyze.sharded import ShardedModule, join_records
from detta_studio.errors import DettaError
from detta_studio.types import Frame, HeadOrientation, Tracks, TrackState
from tests.analyze.people import tud_campus_frame


def _same(one, other):
    return all(np.array_equal(getattr(one, name), getattr(other, name))
               for name in one.__dataclass_fields__)


MODULES = {
    "biternion": lambda options: make_head_module("biternion", {"threads": 1} | options),  # openvino where bf16, else onnx
    "biternion.onnx": lambda options: make_head_module("biternion", {"backend": "onnx", "threads": 1} | options),
    "blazepose": lambda options: make_skeleton_module("blazepose", options),
    "mediapipe": lambda options: make_skeleton_module("mediapipe", options),
    "tinypose": lambda options: make_skeleton_module("tinypose", options),
}


@pytest.mark.parametrize("name", sorted(MODULES))
def test_instances_side_by_side_give_exactly_what_one_instance_gives(name, tud_campus):
    make = MODULES[name]
    frame, tracks = tud_campus_frame(tud_campus, 30, first_id=10)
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
    assert sum(replica.cost.calls for replica in sharded.replicas) == 1 + 2 + 3  # one call per group


class Replica:
    """A head module that records its threads and how many of its calls ran at once, takes ``delay_s`` per call
    and fails on a chosen track."""

    attribute, name = "head", "head.test"

    def __init__(self, fail_on=None, delay_s=0.0):
        from detta_studio.analyze import AnalysisCost

        self.cost, self.last_skipped, self.fail_on, self.delay_s = AnalysisCost(), {}, fail_on, delay_s
        self.threads, self.running, self.most_at_once = set(), 0, 0

    def analyze(self, frame, tracks):
        import time

        self.threads.add(threading.current_thread().name)
        self.running += 1
        self.most_at_once = max(self.most_at_once, self.running)
        try:
            time.sleep(self.delay_s)
            if self.fail_on is not None and self.fail_on in tracks.ids:
                raise DettaError(f"replica failed on track {self.fail_on}")
            self.cost.add(0.0, len(tracks))
            return HeadOrientation(tracks.ids, tracks.ids * 0.1 + frame.index, np.ones(len(tracks)))
        finally:
            self.running -= 1


def _tracks(n):
    return Tracks(np.arange(n), np.tile([0.0, 0.0, 10.0, 20.0], (n, 1)), np.zeros(n, np.int64),
                  np.full(n, TrackState.CONFIRMED, np.int8))


def _frame(index=0):
    return Frame(0, index, np.zeros((4, 4, 3), np.uint8))


def test_groups_are_contiguous_joined_in_order_and_run_on_threads_of_the_modules_own():
    replicas = [Replica(), Replica()]
    sharded = ShardedModule(replicas)
    record = sharded.analyze(_frame(), _tracks(5))
    assert record.track_ids.tolist() == [0, 1, 2, 3, 4] and np.allclose(record.yaw_rad, np.arange(5) * 0.1)
    assert sorted(replica.cost.last_crops for replica in replicas) == [2, 3] and sharded.cost.last_crops == 5
    assert threading.current_thread().name not in replicas[0].threads | replicas[1].threads
    sharded.close()


def test_calls_started_on_a_shared_pool_overlap_yet_each_replica_serves_one_group_at_a_time():
    from concurrent.futures import ThreadPoolExecutor

    replicas = [Replica(delay_s=0.02), Replica(delay_s=0.02)]
    sharded = ShardedModule(replicas)
    with ThreadPoolExecutor(2) as pool:  # as a pipelined run: frame 1's groups start before frame 0's are done
        first, second = sharded.start(_frame(0), _tracks(4), pool), sharded.start(_frame(1), _tracks(3), pool)
        one, other = first(), second()
    assert one.track_ids.tolist() == [0, 1, 2, 3] and np.allclose(one.yaw_rad, np.arange(4) * 0.1)
    assert other.track_ids.tolist() == [0, 1, 2] and np.allclose(other.yaw_rad, np.arange(3) * 0.1 + 1)
    assert [replica.most_at_once for replica in replicas] == [1, 1]
    assert sum(replica.cost.calls for replica in replicas) == 4 and sharded.cost.calls == 2
    assert sharded.cost.last_crops == 3 and sharded.cost.crops == 7


def test_calls_started_whole_run_side_by_side_each_on_one_replica():
    from concurrent.futures import ThreadPoolExecutor

    replicas = [Replica(delay_s=0.05), Replica(delay_s=0.05)]
    sharded = ShardedModule(replicas)
    with ThreadPoolExecutor(2) as pool:  # as a pipelined run overlapping frames: each frame's call whole
        first, second = (sharded.start(_frame(index), _tracks(n), pool, groups=1) for index, n in ((0, 4), (1, 3)))
        one, other = first(), second()
    assert one.track_ids.tolist() == [0, 1, 2, 3] and np.allclose(other.yaw_rad, np.arange(3) * 0.1 + 1)
    assert sorted(replica.cost.crops for replica in replicas) == [3, 4]  # the second call took the free replica
    assert [replica.cost.calls for replica in replicas] == [1, 1] and [replica.most_at_once for replica in replicas] == [1, 1]
    assert sharded.cost.calls == 2 and sharded.cost.crops == 7


def test_an_error_in_a_group_reaches_the_caller_after_every_group_ended():
    for failing in (4, 0):  # a track of the second group, of the first
        sharded = ShardedModule([Replica(fail_on=failing, delay_s=0.05), Replica(fail_on=failing, delay_s=0.05)])
        with pytest.raises(DettaError, match=f"replica failed on track {failing}"):
            sharded.analyze(_frame(), _tracks(6))
        assert sum(replica.cost.crops for replica in sharded.replicas) == 3  # the other group had ended
        sharded.close()
    with pytest.raises(DettaError, match="instances of one module"):
        ShardedModule([])


def test_join_records_keeps_every_field_in_order():
    one = HeadOrientation(np.array([1, 2]), np.array([0.1, 0.2]), np.array([3.0, 4.0]), np.array([False, True]))
    two = HeadOrientation(np.array([7]), np.array([0.7]), np.array([5.0]))
    joined = join_records([one, HeadOrientation.empty(), two])
    assert joined.track_ids.tolist() == [1, 2, 7] and joined.predicted.tolist() == [False, True, False]
    assert joined.confidence.tolist() == [3.0, 4.0, 5.0] and join_records([two]) is two
