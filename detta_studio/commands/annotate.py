"""Annotate a recording in the browser: boxes per track, head yaw, 8 upper-body joints (the annotation tool).

Serves the UI and its REST API (OpenAPI at /openapi.json) on 127.0.0.1 and prints the URL. Every edit is saved
at once in a SQLite file beside the recording (REC.annotations.sqlite) unless --db names another.
Examples:
  detta annotate recordings/synthetic-seed0.mcap
  detta annotate /tmp/tud.mcap --db /tmp/tud.sqlite --port 8766
  detta annotate /tmp/tud.mcap --results /tmp/tud-results.mcap   # prefill from a `detta run` output
"""

from __future__ import annotations

import argparse
import sys

DEFAULT_PORT = 8766


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="MCAP recording to annotate")
    parser.add_argument("--db", help="annotation database (default: REC.annotations.sqlite beside the recording)")
    parser.add_argument("--results", help="results MCAP of `detta run` to prefill tracks, head yaw and joints from")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port (default {DEFAULT_PORT}; 0 = any free port)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to bind (default 127.0.0.1; anything else exposes the tool to the network)")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from annotator.app import AnnotatorConfig
    from annotator.server import is_loopback, serve
    from detta_studio.errors import DettaError
    from detta_studio.files import check_outputs

    if not 0 <= args.port <= 65535:
        raise DettaError(f"--port {args.port}: expected 0..65535")
    check_outputs({"--db": args.db}, [args.recording, args.results])
    if args.results:
        check_results_belong(Path(args.results), Path(args.recording))
    config = AnnotatorConfig(recording=Path(args.recording), db=Path(args.db) if args.db else None,
                             results=Path(args.results) if args.results else None)
    if not is_loopback(args.host):
        print(f"warning: serving on {args.host}: anyone who can reach it can read the recording and edit", file=sys.stderr)

    def announce(url: str) -> None:
        print(f"annotating {args.recording} → {config.db_path}", flush=True)
        print(f"open {url}  (Ctrl+C to stop)", flush=True)

    serve(config, args.host, args.port, announce)
    return 0


def check_results_belong(results_path, recording_path) -> None:
    """Refuses (one line) a ``--results`` file computed on another recording, before the server starts."""
    from annotator.prefill import check_results_of
    from detta_studio.recording.reader import Recording

    with Recording(recording_path) as recording, Recording(results_path) as results:
        check_results_of(results, recording)
