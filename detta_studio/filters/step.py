"""The analysis step of one attribute: schedule, observe the scheduled tracks, filter every track.

Everything that replays or runs the analysis uses this one object — the pipeline (where the observations come
from the analysis module), the free-flight replay and the viewer's re-filtering (cached observations), the
filtering benchmark (synthetic ones). Per frame, for the live tracks ``track_ids`` (N,) with their ``boxes``
(N, 4) ``x, y, w, h`` px (or None):

1. :meth:`AnalysisStep.select`: the scheduler picks the tracks due now (with their motion rates if it asks);
2. :meth:`AnalysisStep.observe`: the caller's ``analyse(due)`` gives the observations of the due tracks (it is
   not called when none is due: the observation is then an empty record);
3. :meth:`AnalysisStep.fold`: the filter folds them in and predicts the other tracks.

:meth:`AnalysisStep.step` does the three in order. The pipeline calls :meth:`AnalysisStep.select` and
:meth:`AnalysisStep.fold` itself, with the modules' work between them on threads (a pipelined run), and builds the
schedulers on a slot table of their own (``scheduler_slots``) so that it can select frame t+1 before frame t is
folded in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from detta_studio.filters.attributes import FilterConfig, HeadFilter, SkeletonFilter
from detta_studio.filters.scheduler import Scheduler, ScheduleConfig, SchedulerFactory, free_flight_schedulers
from detta_studio.filters.slots import TrackSlots
from detta_studio.types import HeadOrientation, Skeleton

Observation = HeadOrientation | Skeleton
"""The record an attribute's module returns and its filter gives back."""

ATTRIBUTE_FILTERS: dict[str, type[HeadFilter] | type[SkeletonFilter]] = {"head": HeadFilter, "skeleton": SkeletonFilter}
"""Attribute → its filter class (both take ``(config, track_motion, slots)``)."""


class AttributeFilter(Protocol):
    """What the step needs of a filter (:class:`HeadFilter`, :class:`SkeletonFilter`)."""

    record: type

    def step(self, track_ids: np.ndarray, timestamp_ns: int, observation: Observation | None,
             boxes: np.ndarray | None = None) -> Observation: ...

    def motion_rate(self, track_ids: np.ndarray, boxes: np.ndarray | None = None) -> np.ndarray: ...


@dataclass(frozen=True)
class StepResult:
    """One attribute after one frame: ``due`` (N,) bool, the tracks scheduled; ``raw``: their observations
    (an empty record when none was due; None when the source had none); ``filtered``: estimates of every track."""

    due: np.ndarray
    raw: Observation | None
    filtered: Observation


class AnalysisStep:
    """Scheduler + filter of one attribute on a slot table shared with the run's other per-track state."""

    def __init__(self, attribute: str, scheduler: Scheduler, filter: AttributeFilter) -> None:
        self.attribute = attribute
        self.scheduler = scheduler
        self.filter = filter

    @classmethod
    def build(cls, attribute: str, filter_config: FilterConfig, schedule: ScheduleConfig = ScheduleConfig(),
              slots: TrackSlots | None = None, schedulers: SchedulerFactory | None = None,
              scheduler_slots: TrackSlots | None = None) -> AnalysisStep:
        """The step of ``attribute`` ("head" or "skeleton"): its scheduler from ``schedulers`` (default: the
        free-flight scheduler of ``schedule``), its filter from ``filter_config`` (keeping motion rates when the
        scheduler uses them), both on ``slots`` (default: a table of their own) — or the scheduler on
        ``scheduler_slots``, so that it can select frame t+1 before the filter has folded frame t in."""
        slots = TrackSlots() if slots is None else slots
        scheduler = (schedulers or free_flight_schedulers(schedule))(attribute, slots if scheduler_slots is None else scheduler_slots)
        return cls(attribute, scheduler, ATTRIBUTE_FILTERS[attribute](filter_config, scheduler.uses_motion, slots))

    def select(self, track_ids: np.ndarray, boxes: np.ndarray | None = None, eligible: np.ndarray | None = None) -> np.ndarray:
        """Advances the schedule one frame: (N,) bool, the tracks to analyse now; ``eligible`` (N,) bool or None
        (all): tracks that may be analysed."""
        rate = self.filter.motion_rate(track_ids, boxes) if self.scheduler.uses_motion else None
        return self.scheduler.select(track_ids, rate, eligible)

    def observe(self, due: np.ndarray, analyse: Callable[[np.ndarray], Observation | None]) -> Observation | None:
        """``analyse(due)`` — the observations of the due tracks — or an empty record when none is due."""
        return analyse(due) if due.any() else self.filter.record.empty()

    def fold(self, track_ids: np.ndarray, boxes: np.ndarray | None, timestamp_ns: int, observation: Observation | None) -> Observation:
        """Filtered estimates of every track at ``timestamp_ns`` after folding in ``observation``."""
        return self.filter.step(track_ids, timestamp_ns, observation, boxes)

    def step(self, track_ids: np.ndarray, boxes: np.ndarray | None, timestamp_ns: int,
             analyse: Callable[[np.ndarray], Observation | None], eligible: np.ndarray | None = None) -> StepResult:
        """:meth:`select`, :meth:`observe` and :meth:`fold` of one frame."""
        due = self.select(track_ids, boxes, eligible)
        raw = self.observe(due, analyse)
        return StepResult(due, raw, self.fold(track_ids, boxes, timestamp_ns, raw))
