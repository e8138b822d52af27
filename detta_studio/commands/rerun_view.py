"""Show a results file (or a recording's ground truth) in Rerun: write an .rrd and/or serve the web viewer.

Logs every frame through the Rerun sink: image, detections, track boxes with ids, head arrows and skeletons
(raw, filtered, ground truth) and per-track curves. SOURCE is a results MCAP from detta run, or any recording
(then only its images and ground truth are shown). The web viewer binds 127.0.0.1.
Examples:
  detta rerun /tmp/results.mcap --rrd /tmp/results.rrd
  detta rerun /tmp/results.mcap --serve --serve-port 9090
"""

from __future__ import annotations

import argparse

from detta_studio.viz.options import add_rerun_options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", help="results MCAP (detta run) or a recording")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_rerun_options(parser)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from detta_studio.files import check_outputs
    from detta_studio.viz.options import RerunOutput
    from detta_studio.viz.replay import show_in_rerun

    check_outputs({"--rrd": args.rrd}, [args.source])
    output = RerunOutput.from_args(args, Path(args.source).stem, required=True, live=False)  # a file: send it whole
    show_in_rerun(args.source, output, not args.no_progress)
    return 0
