"""Open a recording, and optionally its results, in the browser (viser, on 127.0.0.1).

Shows a 3D scene (camera frustum, depth point cloud, tracks as ground markers with raw / filtered / ground-truth
head arrows), the image with the overlays, a timeline with play/pause, and a panel with g, h and stride per
attribute that re-runs the filtering on the results' raw observations and updates the curves and the PCO / PCKh
scores against ground truth.
Examples:
  detta view recordings/synthetic-seed0.mcap --results /tmp/results.mcap
  detta view /tmp/tud.mcap --port 8081
"""

from __future__ import annotations

import argparse

DEFAULT_PORT = 8080


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="the MCAP recording")
    parser.add_argument("--results", metavar="RESULTS.mcap", help="results of detta run on this recording")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"port on 127.0.0.1 (default {DEFAULT_PORT})")


def run(args: argparse.Namespace) -> int:
    import signal
    import threading

    from detta_studio.recording.reader import Recording
    from detta_studio.recording.results import check_results_source, read_results
    from detta_studio.viz.viser_app import ViserApp

    with Recording(args.recording) as recording:
        stored = None
        if args.results:
            with Recording(args.results) as results:
                stored = read_results(results)
            check_results_source(stored, recording)
        app = ViserApp(recording, stored, args.port)
        stop = threading.Event()
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
        print(f"viser app: {app.url} (Ctrl-C to stop)", flush=True)
        try:
            while not stop.wait(0.5):
                pass
        except KeyboardInterrupt:
            pass
        finally:
            app.stop()
    return 0
