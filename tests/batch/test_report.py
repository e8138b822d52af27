"""The batch report's tables without a cluster: rows of a recording without evaluation and of a failed one."""

from __future__ import annotations

from detta_studio.batch.report import batch_report, format_markdown, format_table, recording_row
from detta_studio.evaluate.quality import format_number


def test_a_cell_is_rounded_or_a_dash_when_not_measured():
    assert format_number(None) == "–"
    assert format_number(61.84) == "61.8"
    assert format_number(7.126, 2) == "7.13"


def test_rows_without_scores_show_dashes_and_a_failure_its_line():
    stats = {"frames": 10, "seconds": 1.3, "hz": 7.7, "batch": {"usage": {"wall_s": 2.0, "cpu_s": 1.5}, "worker": {}}}
    rows = [recording_row("a", "a.mcap", stats, None), recording_row("b", "b.mcap", None, "b.mcap: not a readable MCAP")]
    report = batch_report(rows, {"a": stats}, 3.0, {"per_task": {"num_cpus": 1}}, {})
    lines = format_table(report).splitlines()
    assert lines[1].split() == ["a", "done", "10", "1.3", "7.7", "–", "–", "–", "–", "–"]
    assert lines[2].split() == ["b", "failed"]
    assert "failed b: b.mcap: not a readable MCAP" in lines
    assert "| a | done | 10 | 1.3 | 7.7 | – | – | – | – | – |" in format_markdown(report)
