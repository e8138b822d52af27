"""One analysis module as several instances side by side: the tracks of a call split among them.

A pipelined run (``detta run --workers N``) gives each analysis module N instances (replicas) of the same module and
config. :meth:`ShardedModule.start` cuts the given tracks into up to N contiguous groups of nearly equal size (or
fewer, down to one: the call whole, where a run overlaps frames instead) and hands each group to a thread pool (in
a pipelined run, the run's module threads, shared by both modules), where it is analysed by whichever replica is
free; the function it returns waits for the groups and joins their records in the tracks' order.
:meth:`ShardedModule.analyze` does both on threads of the module's own. The heavy work of every shipped module
(ONNX Runtime, OpenVINO, mediapipe's graph, OpenCV's resampling) releases the GIL, so the groups run on separate
cores where they are free; a replica is called by one thread at a time, so modules need not be thread-safe.

The records are those of one instance analysing all the tracks in one call as long as a crop's result does not
depend on the other crops of its call: true of ``biternion`` (ONNX Runtime), ``blazepose`` (float32 on ONNX Runtime
and bfloat16 on OpenVINO, each checked bit for bit for passes of 1, 4 and all crops) and ``mediapipe`` (one crop at
a time); ``tests/analyze/test_sharded.py`` checks each against one instance.
"""

from __future__ import annotations

import dataclasses
import queue
import time
from collections.abc import Callable
from concurrent.futures import Executor, ThreadPoolExecutor, wait

import numpy as np

from detta_studio.analyze import AnalysisCost, AnalysisModule
from detta_studio.analyze.crops import CropBatch
from detta_studio.errors import DettaError
from detta_studio.types import Frame, HeadOrientation, Skeleton, Tracks


def join_records(records: list[HeadOrientation | Skeleton]) -> HeadOrientation | Skeleton:
    """The rows of ``records`` (all of one type; not empty) one after the other, as one record."""
    kind = type(records[0])
    if len(records) == 1:
        return records[0]
    return kind(*(np.concatenate([getattr(record, field.name) for record in records])
                  for field in dataclasses.fields(kind)))


@dataclasses.dataclass(frozen=True)
class _Group:
    """One group's outcome: its record, skipped tracks and crops, and when its replica began and ended
    (``time.perf_counter``, s)."""

    record: HeadOrientation | Skeleton
    skipped: dict[int, str]
    crops: int
    began: float
    ended: float


class ShardedModule:
    """An :class:`~detta_studio.analyze.AnalysisModule` made of ``replicas`` (instances of one module with one
    config; see the module docstring). ``cost``: the calls of this object (seconds from the first group's start to
    the last group's end, crops of all groups); ``last_skipped``: the groups' skipped tracks."""

    def __init__(self, replicas: list[AnalysisModule]) -> None:
        if not replicas or len({(type(replica), replica.name) for replica in replicas}) != 1:
            raise DettaError("sharded module: needs one or more instances of one module")
        self.replicas = list(replicas)
        self.name, self.attribute = replicas[0].name, replicas[0].attribute
        self.cost = AnalysisCost()
        self.last_skipped: dict[int, str] = {}
        self._free: queue.SimpleQueue = queue.SimpleQueue()  # the replicas no thread is using
        for replica in self.replicas:
            self._free.put(replica)
        self._pool: ThreadPoolExecutor | None = None  # analyze()'s own threads, made at its first call

    def crops(self, frame: Frame, tracks: Tracks) -> CropBatch:
        """The crops the module cuts for ``tracks`` (the first replica's)."""
        return self.replicas[0].crops(frame, tracks)

    def start(self, frame: Frame, tracks: Tracks, pool: Executor, groups: int | None = None) -> Callable[[], HeadOrientation | Skeleton]:
        """Hands up to ``groups`` (default: one per replica) contiguous groups of ``tracks`` to ``pool`` and returns
        a function that waits for the groups and returns their records joined in order (it raises a group's error
        once every group has ended). Call these functions in the order of their calls of :meth:`start` (several may
        be pending at once, each on a replica of its own while it runs), so that ``cost`` and ``last_skipped``
        follow that order."""
        count = min(len(self.replicas), groups or len(self.replicas), max(len(tracks), 1))
        futures = [pool.submit(self._analyse_group, frame, tracks.take(rows))
                   for rows in np.array_split(np.arange(len(tracks)), count)]

        def records() -> HeadOrientation | Skeleton:
            wait(futures)  # every group ends (or fails) before this returns: no replica is left running
            done = [future.result() for future in futures]  # raises a group's error
            self.last_skipped = {track: reason for group in done for track, reason in group.skipped.items()}
            self.cost.add(max(group.ended for group in done) - min(group.began for group in done),
                          sum(group.crops for group in done))
            return join_records([group.record for group in done])

        return records

    def analyze(self, frame: Frame, tracks: Tracks) -> HeadOrientation | Skeleton:
        """The records of ``tracks``: up to one contiguous group of tracks per replica, side by side on threads of
        the module's own, joined in order."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(len(self.replicas), thread_name_prefix=f"{self.name}-replica")
        return self.start(frame, tracks, self._pool)()

    def _analyse_group(self, frame: Frame, tracks: Tracks) -> _Group:
        """One group of tracks on a free replica."""
        replica = self._free.get()  # waits only while more groups run at once than there are replicas
        try:
            began = time.perf_counter()
            record = replica.analyze(frame, tracks)
            return _Group(record, dict(replica.last_skipped), replica.cost.last_crops, began, time.perf_counter())
        finally:
            self._free.put(replica)

    def close(self) -> None:
        """Stops the module's own threads and closes the replicas that can be closed."""
        if self._pool is not None:
            self._pool.shutdown()
        for replica in self.replicas:
            if hasattr(replica, "close"):
                replica.close()
