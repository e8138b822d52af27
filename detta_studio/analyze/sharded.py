"""One analysis module as several instances side by side: the tracks of a call split among them.

A pipelined run (``detta run --workers N``) gives each analysis module N instances (replicas) of the same module and
config. :meth:`ShardedModule.analyze` cuts the given tracks into up to N contiguous groups of nearly equal size,
lets each replica analyse one group — the first in the calling thread, the others in threads of the module's own —
and joins their records in the tracks' order. The heavy work of every shipped module (ONNX Runtime, mediapipe's
graph, OpenCV's resampling) releases the GIL, so the groups run on separate cores where they are free; a replica is
called by one thread at a time, so modules need not be thread-safe.

The records are those of one instance analysing all the tracks in one call as long as a crop's result does not
depend on the other crops of its call: true of ``biternion`` (ONNX Runtime), ``blazepose`` (float32 on ONNX Runtime
and bfloat16 on OpenVINO, each checked bit for bit for passes of 1, 4 and all crops) and ``mediapipe`` (one crop at
a time); ``tests/analyze/test_sharded.py`` checks each against one instance.
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import ThreadPoolExecutor, wait

import numpy as np

from detta_studio.analyze import AnalysisCost, AnalysisModule, Timer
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


class ShardedModule:
    """An :class:`~detta_studio.analyze.AnalysisModule` made of ``replicas`` (instances of one module with one
    config; see the module docstring). ``cost``: the calls of this object (wall time of the whole call, crops of all
    groups); ``last_skipped``: the groups' skipped tracks."""

    def __init__(self, replicas: list[AnalysisModule]) -> None:
        if not replicas or len({(type(replica), replica.name) for replica in replicas}) != 1:
            raise DettaError("sharded module: needs one or more instances of one module")
        self.replicas = list(replicas)
        self.name, self.attribute = replicas[0].name, replicas[0].attribute
        self.cost = AnalysisCost()
        self.last_skipped: dict[int, str] = {}
        self._pool = (ThreadPoolExecutor(len(replicas) - 1, thread_name_prefix=f"{self.name}-replica")
                      if len(replicas) > 1 else None)

    def crops(self, frame: Frame, tracks: Tracks) -> CropBatch:
        """The crops the module cuts for ``tracks`` (the first replica's)."""
        return self.replicas[0].crops(frame, tracks)

    def analyze(self, frame: Frame, tracks: Tracks) -> HeadOrientation | Skeleton:
        """The records of ``tracks``: up to one contiguous group of tracks per replica, side by side, joined in order."""
        with Timer() as timer:
            groups = np.array_split(np.arange(len(tracks)), min(len(self.replicas), max(len(tracks), 1)))
            used = self.replicas[: len(groups)]
            beside = [self._pool.submit(replica.analyze, frame, tracks.take(rows))
                      for replica, rows in zip(used[1:], groups[1:])]
            try:
                first = used[0].analyze(frame, tracks.take(groups[0]))
            finally:  # the other groups end (or fail) before this call returns: no replica is left running
                wait(beside)
            records = [first] + [future.result() for future in beside]  # raises a group's error
            self.last_skipped = {track: reason for replica in used for track, reason in replica.last_skipped.items()}
        self.cost.add(timer.seconds, sum(replica.cost.last_crops for replica in used))
        return join_records(records)

    def close(self) -> None:
        """Stops the module's threads and closes the replicas that can be closed."""
        if self._pool is not None:
            self._pool.shutdown()
        for replica in self.replicas:
            if hasattr(replica, "close"):
                replica.close()
