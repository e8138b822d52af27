"""Re-filtering cached raw observations: the pipeline's scheduler and filters, scored against ground truth."""

from __future__ import annotations

import numpy as np
import pytest


from detta_studio.filters import FilterConfig, GHGains, ScheduleConfig  # noqa: E402
from detta_studio.recording.reader import Recording  # noqa: E402
from detta_studio.recording.results import read_results  # noqa: E402
from detta_studio.viz.tuning import CachedSequence, Tuning, refilter, track_curves  # noqa: E402


@pytest.fixture(scope="module")
def sequence(viz_results) -> CachedSequence:
    with Recording(viz_results) as results:
        return CachedSequence.from_results(read_results(results), results.timestamps_ns)


def test_holding_every_observation_reproduces_the_raw_scores(sequence):
    keep = refilter(sequence, Tuning(FilterConfig(kind="keep")))
    assert keep.scores["filtered"]["head"] == pytest.approx(keep.scores["raw"]["head"])
    assert keep.scores["filtered"]["skeleton"]["pckh"] == pytest.approx(keep.scores["raw"]["skeleton"]["pckh"])
    raw, filtered = sequence.head_raw[7], keep.head[7]
    order = np.argsort(filtered.track_ids)
    np.testing.assert_allclose(filtered.yaw_rad[order], raw.yaw_rad)
    assert not filtered.predicted.any()


def test_gains_and_strides_change_the_estimates(sequence):
    paper = refilter(sequence, Tuning())
    sluggish = refilter(sequence, Tuning(FilterConfig(gh=GHGains(head_g=0.05, head_h=0.0))))
    assert paper.scores["filtered"]["head"]["mae_deg"] != sluggish.scores["filtered"]["head"]["mae_deg"]
    strided = refilter(sequence, Tuning(schedule=ScheduleConfig.every(3)))
    predicted = np.concatenate([h.predicted for h in strided.head[1:]])
    assert 0.5 < predicted.mean() < 0.8  # about two frames in three are predictions
    assert strided.scores["filtered"]["head"]["n"] == paper.scores["filtered"]["head"]["n"]  # same people scored
    assert strided.seconds < 1.0


def test_scores_count_every_matched_person(sequence):
    scores = refilter(sequence, Tuning()).scores["raw"]
    assert scores["head"]["n"] == 16 * 2 + 8  # two people until frame 15, then one
    assert 0 <= scores["head"]["pco"] <= 100 and scores["skeleton"]["pckh"]["mean"] > 50


def test_track_curves_are_nan_where_the_track_is_absent(sequence):
    refiltered = refilter(sequence, Tuning())
    curves = track_curves(sequence, refiltered, 2)
    assert np.isfinite(curves["yaw_raw_deg"][:16]).all() and np.isnan(curves["yaw_raw_deg"][16:]).all()
    assert np.isfinite(curves["yaw_truth_deg"][:16]).all()
    assert np.nanmax(curves["joint_error_raw_px"]) < 30


def test_tuning_starts_from_the_runs_configuration():
    tuning = Tuning.of_run({"filter": {"kind": "kalman", "head_g": 0.3}, "schedule": {"head_stride": 3, "stagger": False}})
    assert (tuning.filter.kind, tuning.filter.gh.head_g, tuning.schedule.head_stride, tuning.schedule.skeleton_stride,
            tuning.schedule.stagger) == ("kalman", 0.3, 3, 1, False)
    assert Tuning.of_run({"schedule": {"adaptive": True}}).schedule.adaptive  # replayed as it ran
    assert Tuning.of_run({"filter": {"kind": "no such filter"}}) == Tuning()
    assert Tuning.of_run({"test": "noisy ground truth"}) == Tuning()
