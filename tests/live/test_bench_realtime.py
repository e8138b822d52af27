"""`detta bench realtime`: the fixed strides it compares against cost no more than the deadline scheduler's analyses;
its JSON keeps the issue's shape."""

from __future__ import annotations

import json

import numpy as np
import pytest

from detta_studio.bench.realtime import stride_costing_at_most
from detta_studio.cli import main
from detta_studio.filters import FreeFlightScheduler
from detta_studio.paths import SHARED_DATA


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


def test_the_json_keeps_the_issues_shape_with_one_row_per_repeat(tmp_path) -> None:
    if not (SHARED_DATA / "mot15" / "TUD-Campus" / "img1").is_dir():
        pytest.skip(f"{SHARED_DATA / 'mot15' / 'TUD-Campus'} is absent")
    out = tmp_path / "realtime.json"
    assert main(["bench", "realtime", "--recordings", "tud-campus", "--budgets", "66", "--repeats", "2", "--no-fixed",
                 "--no-equal-cost", "--json", str(out)]) == 0
    runs = json.loads(out.read_text())["runs"]
    assert [(run["recording"], run["budget_ms"], run["repeat"]) for run in runs] == [("tud-campus", 66.0, 0), ("tud-campus", 66.0, 1)]
    for run in runs:
        assert run["achieved_hz"] > 0 and run["dropped_frames"] >= 0
        assert 0 < run["latency_ms"]["p50"] <= run["latency_ms"]["p95"] <= run["latency_ms"]["max"]
        assert set(run["effective_stride"]) == {"head", "skeleton"} and set(run["quality"]) == {"pco", "pckh_mean"}
        assert "fixed_stride_quality" in run and run["load_average_1min"]["before"] >= 0
