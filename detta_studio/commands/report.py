"""Write a self-contained HTML report of one pipeline run (no network needed to view it).

The page shows the configuration, time per stage, tracking scores against the ground truth, raw vs filtered
tables, per-track curves (head yaw, joint offset) and error histograms as plots, and thumbnails of frames with
the overlays. RUN.mcap is a results file of `detta run` (or the studio); runs written before results files carried
their stats take them from --stats (the --json file of `detta run`).
Examples:
  detta report /tmp/results.mcap --out /tmp/report.html
  detta report /tmp/detta-demo/results.mcap --out /tmp/report.html --stats /tmp/detta-demo/stats.json
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("results", metavar="RUN.mcap", help="results MCAP of a pipeline run")
    parser.add_argument("--out", required=True, help="HTML file to write")
    parser.add_argument("--stats", metavar="FILE", help="the run's stats JSON, when the results file does not carry them")


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from detta_studio.errors import DettaError
    from detta_studio.report.html import write_report

    stats = None
    if args.stats:
        try:
            stats = json.loads(Path(args.stats).read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise DettaError(f"--stats {args.stats}: not a readable JSON file ({error})") from None
    print(f"wrote {write_report(args.results, args.out, stats)}")
    return 0
