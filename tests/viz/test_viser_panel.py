"""The viser panel compares like with like: its raw column scores observations only where the module ran (as
`detta run` and the demo report them), its curves run on seconds (not epoch dates) and leave the ±180° seam open."""

from __future__ import annotations

import numpy as np

from detta_studio.recording.reader import Recording
from detta_studio.recording.results import McapResultsSink, read_results
from detta_studio.report.summary import quality_of
from detta_studio.types import HeadOrientation
from detta_studio.viz.ports import free_port
from detta_studio.viz.viser_app import ViewerState, ViserApp, open_at_wrap
from tests.viz.conftest import noisy_results


def _every_other_frame(recording_path, results_path):
    """Results whose raw head yaw exists only on even frames, as a stride-2 run writes them."""
    with Recording(recording_path) as recording, McapResultsSink(results_path, recording, {"schedule": {"head_stride": 2}}) as sink:
        for result in noisy_results(recording):
            if result.frame.index % 2:
                result = type(result)(**{**vars(result), "head_raw": HeadOrientation.empty()})
            sink.write(result)
    return results_path


def test_raw_column_scores_only_analysed_frames(viz_recording, tmp_path):
    results = _every_other_frame(viz_recording, tmp_path / "stride2.mcap")
    with Recording(viz_recording) as recording, Recording(results) as opened:
        stored = read_results(opened)
        state = ViewerState(recording, stored)
        expected = quality_of(stored)["head"]["raw"]
        assert state.raw_quality["head"] == expected
        counted_misses = state.sequence.raw_scores["head"]  # every frame, misses where nothing was observed
        assert counted_misses["n"] > expected["n"]
        assert expected["pco"] > counted_misses["pco"] + 20  # about half the frames were no misses at all
        app = ViserApp(recording, stored, free_port())
        try:
            assert app.wait_idle(30)
            assert "raw (analysed frames)" in app.metrics.content
            assert f"{expected['pco']:.1f} %" in app.metrics.content
            assert app.yaw_plot.scales["x"]["time"] is False
            np.testing.assert_allclose(app.yaw_plot.data[0][:3], [0.0, 0.1, 0.2])  # seconds at 10 fps
        finally:
            app.stop()


def test_yaw_curves_open_at_the_seam():
    curve = np.array([170.0, 178.0, -178.0, -170.0, np.nan, -160.0, 10.0])
    opened = open_at_wrap(curve)
    assert np.isnan(opened[2]) and np.isfinite(opened[3])  # 178 → -178 crosses the seam
    assert np.isfinite(opened[5]) and np.isfinite(opened[6])  # across a gap and a 170° step: no seam
