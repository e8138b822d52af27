"""Per-track temporal filtering and the free-flight scheduler.

Layers, bottom up (each usable on its own):

* :class:`GHFilter` (the paper's g-h filter, circular form for angles), :class:`KalmanCVFilter`,
  :class:`OneEuroFilter`: batches of N rows × D scalar filters, ``predict(dt_s)`` / ``update(rows, z, observed,
  weight)`` on whole arrays (:mod:`~detta_studio.filters.base`);
* :func:`filter_sequence`: run one of them over a (T, D) sequence with gaps — e.g. to interpolate keyframes;
* :class:`FilterBank`: one filter row per live track id, created at the first observation, reset by a new id,
  dropped with the track, predicted by Δt from timestamps;
* :class:`HeadFilter`, :class:`SkeletonFilter`: the banks for the project's records, built from a
  :class:`FilterConfig` and the :data:`FILTERS` registry;
* :class:`FreeFlightScheduler`: which tracks a module analyses in a frame (stride, staggered phases, adaptive),
  configured by :class:`ScheduleConfig`; any :class:`Scheduler` can take its place;
* :class:`AnalysisStep`: one attribute's schedule → observe → filter step, what every run and replay uses.
"""

from detta_studio.filters.attributes import FILTERS, FilterConfig, GHGains, HeadFilter, KalmanNoise, OneEuroParameters, SkeletonFilter
from detta_studio.filters.bank import BankOutput, FilterBank
from detta_studio.filters.base import TemporalFilter
from detta_studio.filters.gh import GHFilter
from detta_studio.filters.kalman import KalmanCVFilter
from detta_studio.filters.one_euro import OneEuroFilter
from detta_studio.filters.scheduler import ATTRIBUTES, FreeFlightScheduler, Scheduler, ScheduleConfig, SchedulerFactory
from detta_studio.filters.sequence import filter_sequence
from detta_studio.filters.step import AnalysisStep, StepResult

__all__ = [
    "ATTRIBUTES",
    "FILTERS",
    "AnalysisStep",
    "BankOutput",
    "FilterBank",
    "FilterConfig",
    "FreeFlightScheduler",
    "GHFilter",
    "GHGains",
    "HeadFilter",
    "KalmanCVFilter",
    "KalmanNoise",
    "OneEuroFilter",
    "OneEuroParameters",
    "ScheduleConfig",
    "Scheduler",
    "SchedulerFactory",
    "SkeletonFilter",
    "StepResult",
    "TemporalFilter",
    "filter_sequence",
]
