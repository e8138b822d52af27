"""`detta bench hog`: both detectors on the same frames, the JSON shape (figures themselves are not asserted)."""

import json

from detta_studio.bench import hog
from detta_studio.detect.hog import HogConfig, pyramid_scales
from detta_studio.cli import main


def test_bench_hog_compares_full_and_ground_scan(tud_recording, pets_recording, tmp_path):
    out = tmp_path / "hog.json"
    assert main(["bench", "hog", str(tud_recording), str(pets_recording), "--frames", "2", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    tud, pets = result["recordings"]["tud-campus"], result["recordings"]["pets09-s2l1"]
    assert not tud["geometry"] and tud["ground_levels"] is None  # no calibration: the full scan both ways
    assert pets["geometry"] and 0 < pets["ground_levels"] < len(pyramid_scales((576, 768), 1.05))  # Tsai calibration
    for figures in (tud, pets):
        assert figures["frames"] == 2 and figures["people"] > 0 and figures["speedup"] > 0 and figures["cpu_ratio"] > 0
        for detector in hog.DETECTORS:
            own = figures["detectors"][detector]
            assert own["frames_per_s"] > 0 and own["cpu_ms_per_frame"] > 0 and 0 <= own["recall"] <= 1
    assert tud["ground_level_costs"] == [] and tud["ground_pixel_share"] is None
    costs = pets["ground_level_costs"]
    assert len(costs) == pets["ground_levels"] and all(level["ms"] > 0 and level["window_rows"] > 0 for level in costs)
    # Features on the band's window rows plus one window (128 rows), less the padding rows past the level's border.
    assert all(level["window_rows"] * 8 + 120 - 16 <= level["feature_rows"] <= level["level_hw"][0] for level in costs)
    assert 0 < pets["ground_pixel_share"] < 1 and result["height_tolerance"] == HogConfig.height_tolerance
    assert result["ground_scale_step"] == HogConfig.ground_scale_step
    assert "ground / full" in hog.format_table(result) and "costliest" in hog.format_table(result)
