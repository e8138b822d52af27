"""The free-flight scheduler: which tracks an analysis module runs on in each frame.

With stride ``s`` a module analyses each track every s-th frame; in between, the track's filter predicts. One
scheduler per module (per-module strides). Rules:

* a new track is analysed on its first frame;
* **staggered** (default): each track gets a phase in 0..s-1, the least used one among the live tracks when it is
  born, and is analysed on the frames whose count ≡ phase (mod s). Each frame then analyses about 1/s of the
  tracks — a flat cost per frame instead of every track at once every s frames. The first gap (birth to the
  phase frame) is between 1 and s frames; every later gap is exactly s;
* **not staggered**: every track is analysed exactly every s frames counted from its birth;
* a track that is not ``eligible`` when due (e.g. the tracker lost it this frame) is analysed at its next eligible
  frame, then returns to its phase;
* **adaptive**: a track is analysed when ``frames since its last analysis × clip(rate / reference_rate, 0.5, 2)
  >= s``, where ``rate`` is its observed attribute motion: a fast-moving (or fast-turning) track is re-analysed
  after as few as s/2 frames, a still one after up to 2·s.

Frames are counted by the scheduler (one :meth:`FreeFlightScheduler.select` call per frame).

:class:`ScheduleConfig` is the one definition of the strides (the pipeline, the free-flight replay and the viewer's
re-filtering all take it); :class:`Scheduler` is what any scheduler offers (e.g. one that follows a time budget
instead of strides), and a :data:`SchedulerFactory` builds one per attribute for a run. :func:`deal_phases` and
:func:`on_phase` are the staggered schedule's two steps; the deadline scheduler (:mod:`detta_studio.live.deadline`)
phase-locks onto the staggered strides with them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from detta_studio.filters.slots import SlotChange, TrackSlots, reindex_rows

ADAPTIVE_RANGE = (0.5, 2.0)
"""Bounds of the adaptive speed factor: intervals range from stride / 2 to 2 · stride frames."""

ATTRIBUTES = ("head", "skeleton")
"""The analysed attributes, one analysis module (and one scheduler and filter) each."""


@dataclass(frozen=True)
class ScheduleConfig:
    """When each module runs on a track (free-flight). Strides in frames; reference rates for ``adaptive``:
    the head turning rate (rad/s) and the joint speed (box heights/s) that keep the nominal stride."""

    head_stride: int = field(default=1, metadata={"help": "analyse each track's head every N-th frame"})
    skeleton_stride: int = field(default=1, metadata={"help": "analyse each track's skeleton every N-th frame"})
    stagger: bool = field(default=True, metadata={"help": "spread tracks over the stride's phases (flat cost per frame)"})
    adaptive: bool = field(default=False, metadata={"help": "re-analyse moving tracks sooner, still ones later"})
    head_reference_rate: float = field(default=0.5, metadata={"help": "adaptive: head turning rate of the nominal stride, rad/s"})
    skeleton_reference_rate: float = field(default=0.2, metadata={"help": "adaptive: joint speed of the nominal stride, box heights/s"})

    def __post_init__(self) -> None:
        if self.head_stride < 1 or self.skeleton_stride < 1:
            raise ValueError(f"strides must be >= 1, got head {self.head_stride}, skeleton {self.skeleton_stride}")
        if self.head_reference_rate <= 0 or self.skeleton_reference_rate <= 0:
            raise ValueError("adaptive reference rates must be > 0")

    @classmethod
    def every(cls, stride: int, **options) -> ScheduleConfig:
        """Both modules at the same ``stride``; ``options``: the other fields."""
        return cls(head_stride=stride, skeleton_stride=stride, **options)

    def stride(self, attribute: str) -> int:
        """The stride of ``attribute`` ("head" or "skeleton"), frames."""
        return self.head_stride if attribute == "head" else self.skeleton_stride

    def reference_rate(self, attribute: str) -> float:
        """The adaptive reference rate of ``attribute``: rad/s (head) or box heights/s (skeleton)."""
        return self.head_reference_rate if attribute == "head" else self.skeleton_reference_rate


class Scheduler(Protocol):
    """Chooses, once per frame, which live tracks an analysis module analyses.

    ``uses_motion``: :meth:`select` reads ``motion_rate`` (then the attribute's filter keeps each track's observed
    rate of change, and the caller passes it)."""

    uses_motion: bool

    def select(self, track_ids: np.ndarray, motion_rate: np.ndarray | None = None,
               eligible: np.ndarray | None = None) -> np.ndarray:
        """Advances one frame. ``track_ids`` (N,) live tracks; ``motion_rate`` (N,) or None; ``eligible`` (N,)
        bool or None (all): tracks that may be analysed now. Returns (N,) bool: analyse this track now."""
        ...


SchedulerFactory = Callable[[str, TrackSlots], Scheduler]
"""Builds the scheduler of one attribute ("head" or "skeleton") on a run's slot table."""


def free_flight_schedulers(config: ScheduleConfig) -> SchedulerFactory:
    """The factory of :class:`FreeFlightScheduler` s with ``config`` 's stride, staggering and adaptivity."""
    def build(attribute: str, slots: TrackSlots) -> Scheduler:
        return FreeFlightScheduler(config.stride(attribute), config.stagger, config.adaptive, config.reference_rate(attribute), slots)

    return build


class FreeFlightScheduler:
    """``stride`` >= 1 frames between analyses of a track; ``stagger``: spread the tracks over the s phases;
    ``adaptive``: intervals follow each track's motion (``reference_rate`` = the rate, in the units of the
    ``motion_rate`` passed to :meth:`select`, that keeps the nominal stride). ``slots``: a slot table shared with
    other per-track state (default: its own)."""

    def __init__(self, stride: int = 1, stagger: bool = True, adaptive: bool = False, reference_rate: float = 1.0,
                 slots: TrackSlots | None = None) -> None:
        if int(stride) < 1:
            raise ValueError(f"stride must be >= 1, got {stride}")
        if reference_rate <= 0:
            raise ValueError(f"reference_rate must be > 0, got {reference_rate}")
        self.stride = int(stride)
        self.stagger = bool(stagger)
        self.adaptive = bool(adaptive)
        self.reference_rate = float(reference_rate)
        self.frame = -1  # count of the current frame
        self.phase = np.zeros(0, np.int64)  # (S,) phase in 0..stride-1 per slot, -1 = free slot
        self.last_analysed = np.zeros(0, np.int64)  # (S,) frame count of the last analysis, -1 = never
        self.slots = TrackSlots() if slots is None else slots
        self.slots.subscribe(self._apply)

    @property
    def uses_motion(self) -> bool:
        """Adaptive schedules read each track's motion rate."""
        return self.adaptive

    def reset(self) -> None:
        """Forgets every track and restarts the frame count (a new recording)."""
        self.slots.sync(np.zeros(0, np.int64))
        self.frame = -1

    def select(self, track_ids: np.ndarray, motion_rate: np.ndarray | None = None, eligible: np.ndarray | None = None) -> np.ndarray:
        """Advances one frame. ``track_ids`` (N,) live tracks; ``motion_rate`` (N,) each track's observed motion
        (adaptive mode only; None = the reference rate); ``eligible`` (N,) bool, tracks that may be analysed now
        (None = all). Returns (N,) bool: analyse this track now."""
        self.frame += 1
        self.slots.sync(track_ids)
        started = np.flatnonzero(self.phase == -2)  # tracks new since the last frame
        if len(started):
            self._assign_phases(started)
        slots = self.slots.slots
        last = self.last_analysed[slots]
        if self.adaptive:
            rate = np.full(len(slots), self.reference_rate) if motion_rate is None else np.asarray(motion_rate, np.float64)
            factor = np.clip(np.nan_to_num(rate / self.reference_rate, nan=1.0), *ADAPTIVE_RANGE)
            due = (last < 0) | ((self.frame - last) * factor >= self.stride - 1e-9)
        else:
            # On phase, or at the first eligible frame after a missed one.
            due = on_phase(self.frame, self.phase[slots], last, self.stride) | (self.frame - last >= self.stride)
        if eligible is not None:
            due &= np.asarray(eligible, bool)
        self.last_analysed[slots[due]] = self.frame
        return due

    def _apply(self, change: SlotChange) -> None:
        if change.source is not None:
            self.phase = reindex_rows(self.phase, change.source, fill=-1)
            self.last_analysed = reindex_rows(self.last_analysed, change.source, fill=-1)
        self.phase[change.ended] = -1
        self.phase[change.started] = -2  # a phase is chosen at the track's first select()
        self.last_analysed[change.started] = -1

    def _assign_phases(self, slots: np.ndarray) -> None:
        """Phases for new tracks born in this frame (:func:`deal_phases`; not staggered: the birth frame's)."""
        if not self.stagger or self.stride == 1:
            self.phase[slots] = self.frame % self.stride
        else:
            self.phase[slots] = deal_phases(self.phase[self.phase >= 0], len(slots), self.frame, self.stride)


def deal_phases(live_phases: np.ndarray, count: int, frame: int, stride: int) -> np.ndarray:
    """(count,) phases in 0..stride-1 for ``count`` tracks born in frame ``frame``, given the phases of the other
    live tracks (``live_phases``). How many tracks each phase gets: one track at a time onto the least used phase,
    ties going to the one that keeps the first gap longest (the birth frame's own phase first). Which tracks: in
    runs, in the order they are given, the phases in that tie order (the birth phase's run first, the run due
    next frame last). So two strides that give a phase runs of equal size give it the same tracks: the group due in
    the frame after a burst of births is the last tracks either way, which a deadline scheduler that cannot yet
    tell the two strides apart relies on (:mod:`detta_studio.live.deadline`). The staggered
    :class:`FreeFlightScheduler` 's rule."""
    load = np.bincount(live_phases, minlength=stride)
    first_gap = (frame % stride - np.arange(stride)) % stride  # 0 = the birth phase: a gap of s
    # Greedy, one track at a time, onto the least loaded phase = the k smallest (load level, first gap) pairs
    # among each phase's next k levels.
    levels = load[:, None] + np.arange(count)[None, :]  # (stride, count)
    phases = np.broadcast_to(np.arange(stride)[:, None], levels.shape).ravel()
    picked = phases[np.lexsort((np.broadcast_to(first_gap[:, None], levels.shape).ravel(), levels.ravel()))[:count]]
    per_phase = np.bincount(picked, minlength=stride)
    tie_order = np.argsort(first_gap)  # the birth phase first, the phase due next frame last
    return np.repeat(tie_order, per_phase[tie_order])


def on_phase(frame: int, phase: np.ndarray, last_analysed: np.ndarray, stride) -> np.ndarray:
    """Bool, due in frame ``frame`` on a phased schedule: never analysed (``last_analysed`` < 0) or at its
    ``phase`` (frame ≡ phase mod ``stride``). ``phase`` (N,) with an int ``stride``, or (N, K) with ``stride``
    (K,): K strides at once."""
    new = last_analysed < 0 if np.ndim(phase) == 1 else (last_analysed < 0)[:, None]
    return new | ((frame - phase) % stride == 0)
