"""The fixed strides `detta bench realtime` compares against cost no more than the deadline scheduler's analyses."""

from __future__ import annotations

import numpy as np

from detta_studio.bench.realtime import stride_costing_at_most
from detta_studio.filters import FreeFlightScheduler


def fixed_cost(frames, stride: int) -> int:
    scheduler = FreeFlightScheduler(stride)
    return sum(int(scheduler.select(ids, None, confirmed).sum()) for ids, confirmed in frames)


def test_the_fixed_stride_is_the_shortest_that_costs_no_more() -> None:
    ids = np.arange(10)
    confirmed = np.array([True] * 8 + [False] * 2)
    frames = [(ids, confirmed)] * 100
    assert stride_costing_at_most(frames, 800, 1) == 1  # 8 confirmed tracks × 100 frames
    for analyses in (400, 150, 40):
        stride = stride_costing_at_most(frames, analyses, 1)
        assert stride > 1 and fixed_cost(frames, stride) <= analyses < fixed_cost(frames, stride - 1)
    assert stride_costing_at_most(frames, 0, 1) is None
    assert stride_costing_at_most(frames, 3, 1) == 100  # even each new track once costs more: the longest stride
