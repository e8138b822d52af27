"""Browse a folder of recordings in the browser: open them in the annotation tool, Rerun and viser, run the pipeline.

One server on 127.0.0.1 lists every recording of DIR (thumbnail, frames, duration, size, channels, annotation
progress, results files beside it; files dropped into DIR appear without a restart). From there a recording opens
in `detta annotate`, `detta rerun --serve` or `detta view` (started on free loopback ports), the pipeline runs on it
with live progress (and can be cancelled), and a run's stats, evaluation tables and plots are shown.
Examples:
  detta studio                       (the recordings/ folder)
  detta studio /tmp/my-recordings --port 8700
"""

from __future__ import annotations

import argparse

DEFAULT_PORT = 8700


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("folder", nargs="?", help="folder of MCAP recordings (default: the checkout's recordings/; for a wheel install ~/.cache/detta/recordings)")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port on 127.0.0.1 (default {DEFAULT_PORT}; 0 = any free port)")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    import uvicorn

    from annotator.server import listen, url_of
    from detta_studio.errors import DettaError
    from detta_studio.paths import RECORDINGS_DIR
    from detta_studio.studio.app import StudioConfig, create_app

    if not 0 <= args.port <= 65535:
        raise DettaError(f"--port {args.port}: expected 0..65535")
    folder = Path(args.folder) if args.folder else RECORDINGS_DIR
    if not args.folder:
        RECORDINGS_DIR.mkdir(parents=True, exist_ok=True)  # a wheel install's first run: the folder is new
    app = create_app(StudioConfig(folder))
    sock = listen("127.0.0.1", args.port)
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False, lifespan="on"))
    print(f"studio on {folder.resolve()}", flush=True)
    print(f"open {url_of(sock)}  (Ctrl+C to stop)", flush=True)
    try:
        server.run(sockets=[sock])  # its lifespan's shutdown ends the runs and the tools (create_app)
    finally:
        sock.close()
    return 0
