"""`detta bench hog`: both detectors on the same frames, the JSON shape (figures themselves are not asserted)."""

import json

from detta_studio.bench import hog
from detta_studio.detect.hog import pyramid_scales
from detta_studio.cli import main


def test_bench_hog_compares_full_and_ground_scan(tud_recording, pets_recording, tmp_path):
    out = tmp_path / "hog.json"
    assert main(["bench", "hog", str(tud_recording), str(pets_recording), "--frames", "2", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    tud, pets = result["recordings"]["tud-campus"], result["recordings"]["pets09-s2l1"]
    assert not tud["geometry"] and tud["ground_levels"] is None  # no calibration: the full scan both ways
    assert pets["geometry"] and 0 < pets["ground_levels"] < len(pyramid_scales((576, 768), 1.05))  # Tsai calibration
    for figures in (tud, pets):
        assert figures["frames"] == 2 and figures["people"] > 0 and figures["speedup"] > 0
        for detector in hog.DETECTORS:
            own = figures["detectors"][detector]
            assert own["frames_per_s"] > 0 and 0 <= own["recall"] <= 1
    assert "ground / full" in hog.format_table(result)
