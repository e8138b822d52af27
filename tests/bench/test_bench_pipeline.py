"""`detta bench pipeline`: the JSON shape the issue asks for (figures themselves are not asserted)."""

import json

from detta_studio.bench import pipeline
from detta_studio.cli import main


def test_bench_json_has_serial_and_pipelined_hz_latency_and_stages_per_stride(tud_campus, tmp_path):
    out = tmp_path / "bench.json"
    assert main(["bench", "pipeline", "--recordings", "TUD-Campus", "--frames", "4", "--strides", "1", "2",
                 "--head", "none", "--skeleton", "none", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    strides = result["recordings"]["TUD-Campus"]["strides"]
    assert set(strides) == {"1", "2"}
    for cells in strides.values():
        assert set(cells) == {"serial_hz", "pipelined_hz", "latency_ms_p50", "latency_ms_p95", "stages_ms"}
        assert cells["serial_hz"] > 0 and cells["pipelined_hz"] > 0 and 0 < cells["latency_ms_p50"] <= cells["latency_ms_p95"]
        assert set(cells["stages_ms"]) == {"read", "detect", "track", "head", "skeleton", "filter", "sinks"}
    assert result["recordings"]["TUD-Campus"]["frames"] == 4
    for name in ("cores_used", "other_cores"):  # per stride and mode, beside the cells
        figures = result["recordings"]["TUD-Campus"][name]
        assert set(figures) == {"1", "2"} and all(set(modes) == {"serial", "pipelined"} for modes in figures.values())
        assert all(value >= 0 for modes in figures.values() for value in modes.values())
    assert "TUD-Campus" in pipeline.format_table(result)
    assert main(["bench", "pipeline", "--frames", "1"]) == 2
