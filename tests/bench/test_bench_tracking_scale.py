"""`detta bench tracking-scale`: every tracker runs on the synthetic crowd, the JSON shape and the breakdown
(figures themselves are not asserted)."""

import json

from detta_studio.bench import tracking_scale
from detta_studio.cli import main


def test_bench_tracking_scale_times_every_tracker_and_the_online_steps(tmp_path):
    out = tmp_path / "tracking-scale.json"
    assert main(["bench", "tracking-scale", "--people", "4,12", "--frames", "8", "--warmup", "2",
                 "--trackers", "online,trackers.sort", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert list(result["ms_per_frame"]) == ["4", "12"] and result["frames"] == 8
    for row in result["ms_per_frame"].values():
        assert set(row) == {"online", "trackers.sort"} and all(ms > 0 for ms in row.values())
    for shares in result["online_breakdown_percent"].values():
        assert set(shares) == {*tracking_scale.LABELS.values(), "other"}
        assert abs(sum(shares.values()) - 100) < 1e-6
    assert "ms per frame" in tracking_scale.format_table(result)


def test_bench_tracking_scale_refuses_too_few_frames(capsys):
    assert main(["bench", "tracking-scale", "--frames", "5", "--warmup", "5"]) == 2
    assert "--frames larger than --warmup" in capsys.readouterr().err
