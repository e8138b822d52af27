"""`detta bench analysis`: the canvas of real people and the JSON shape (figures themselves are not asserted)."""

import json

import numpy as np

from detta_studio.bench import analysis
from detta_studio.cli import main


def test_people_canvas_holds_the_requested_people(tud_recording):
    frame, tracks = analysis.people_canvas(str(tud_recording), 10)
    assert len(tracks) == 10 and frame.rgb.shape == (2 * analysis.CELL_HW[0], 8 * analysis.CELL_HW[1], 3)
    x, y, w, h = tracks.boxes.T
    assert np.all(x >= 0) and np.all(x + w <= frame.width) and np.all(y + h <= frame.height)
    assert frame.rgb[int(y[0] + h[0] / 2), int(x[0] + w[0] / 2)].any()  # a person, not black


def test_bench_json_has_crops_per_second_per_module_and_batch(tud_recording, tmp_path):
    out = tmp_path / "bench.json"
    assert main(["bench", "analysis", str(tud_recording), "--repeats", "1", "--modules", "head.onnx,head.gcpr15.torch",
                 "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert set(result["modules"]) == {"head.onnx", "head.gcpr15.torch"}
    for figures in result["modules"].values():
        assert set(figures["crops_per_s"]) == {"1", "8", "32"} and all(v > 0 for v in figures["crops_per_s"].values())
        assert set(figures["frame_s"]) == {"1", "5", "20"}
    assert "crops/s @32" in analysis.format_table(result)


def test_skeleton_ratios_are_taken_against_mediapipe():
    figures = {"skeleton.mediapipe": {"crops_per_s": {"1": 10.0, "8": 20.0}, "frame_s": {"20": 2.0}},
               "skeleton.blazepose": {"crops_per_s": {"1": 50.0, "8": 50.0}, "frame_s": {"20": 0.5}},
               "head.onnx": {"crops_per_s": {"1": 400.0, "8": 400.0}, "frame_s": {"20": 0.05}}}
    ratios = analysis.skeleton_ratios(figures)
    assert ratios == {"skeleton.blazepose": {"crops_per_s": {"1": 5.0, "8": 2.5}, "frame_20p": 4.0}}
    assert analysis.skeleton_ratios({"skeleton.blazepose": figures["skeleton.blazepose"]}) == {}
