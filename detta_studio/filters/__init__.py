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
* :class:`FreeFlightScheduler`: which tracks a module analyses in a frame (stride, staggered phases, adaptive).
"""

from detta_studio.filters.attributes import FILTERS, FilterConfig, HeadFilter, SkeletonFilter
from detta_studio.filters.bank import BankOutput, FilterBank
from detta_studio.filters.base import TemporalFilter
from detta_studio.filters.gh import GHFilter
from detta_studio.filters.kalman import KalmanCVFilter
from detta_studio.filters.one_euro import OneEuroFilter
from detta_studio.filters.scheduler import FreeFlightScheduler
from detta_studio.filters.sequence import filter_sequence

__all__ = [
    "FILTERS",
    "BankOutput",
    "FilterBank",
    "FilterConfig",
    "FreeFlightScheduler",
    "GHFilter",
    "HeadFilter",
    "KalmanCVFilter",
    "OneEuroFilter",
    "SkeletonFilter",
    "TemporalFilter",
    "filter_sequence",
]
