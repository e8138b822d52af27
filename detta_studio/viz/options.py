"""The Rerun output options every command that produces frame results shares (``--rrd``, ``--serve``, ports),
and :class:`RerunOutput`, which opens what they ask for.

A command adds the options with :func:`add_rerun_options` and wraps its frame loop in
``with RerunOutput.from_args(args, name) as rerun: ... rerun.write(result)``. This module imports Rerun only
when an output is opened, so ``detta --help`` stays fast.
"""

from __future__ import annotations

import argparse
import os
import signal
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from detta_studio.errors import DettaError

if TYPE_CHECKING:
    from detta_studio.types import FrameResult

DEFAULT_SERVE_PORT = 9090
DEFAULT_GRPC_PORT = 9876
LIVE_FLUSH_S = 0.05
"""A served viewer gets the buffered frames once this many seconds have passed since the last send: every frame
at up to 20 fps, so it lags a frame's results by at most about one frame period (< 100 ms above 10 fps)."""


def add_rerun_options(parser: argparse.ArgumentParser) -> None:
    """Adds ``--rrd``, ``--serve``, ``--serve-port``, ``--grpc-port`` and ``--rrd-depth``."""
    group = parser.add_argument_group("Rerun")
    group.add_argument("--rrd", metavar="FILE", help="write a Rerun recording (.rrd) of every frame")
    group.add_argument("--serve", action="store_true",
                       help="serve the Rerun web viewer on 127.0.0.1, print its URL, keep serving until Ctrl-C")
    group.add_argument("--serve-port", type=int, default=DEFAULT_SERVE_PORT,
                       help=f"port of the web viewer page (default {DEFAULT_SERVE_PORT}; 0 = any free port)")
    group.add_argument("--grpc-port", type=int, default=DEFAULT_GRPC_PORT,
                       help=f"port of the viewer's data server (default {DEFAULT_GRPC_PORT}; 0 = any free port)")
    group.add_argument("--rrd-depth", action="store_true", help="log the depth images too (large)")


def _end_on_sigterm(signum, frame) -> None:
    raise KeyboardInterrupt


class RerunOutput:
    """Streams frame results to an ``.rrd`` file and/or a Rerun web viewer it starts on 127.0.0.1.

    Inside the ``with`` block, :meth:`write` logs one :class:`FrameResult`. On a normal exit the recording is
    completed, and with ``serve`` the viewer keeps serving until Ctrl-C or SIGTERM, then stops (its process
    is ended either way). On an exception nothing is written and the viewer stops. ``live``: a served viewer gets
    frames as they come, at most :data:`LIVE_FLUSH_S` after each (a pipeline run); otherwise it gets them in one batch at the
    end (a replay of a file: far fewer, larger messages, and the viewer fills much sooner, see BENCHMARKS.md).
    """

    def __init__(self, rrd: str | os.PathLike | None = None, serve: bool = False, serve_port: int = DEFAULT_SERVE_PORT,
                 grpc_port: int = DEFAULT_GRPC_PORT, depth: bool = False, recording_name: str | None = None,
                 announce=lambda message: print(message, flush=True), live: bool = True) -> None:
        if rrd is None and not serve:
            raise DettaError("nothing to write: pass --rrd FILE, --serve or both")
        if rrd is not None and Path(rrd).suffix != ".rrd":
            raise DettaError(f"--rrd {rrd}: the file name must end in .rrd")
        self.rrd = None if rrd is None else Path(rrd)
        self.serve = serve
        self.serve_port, self.grpc_port = serve_port, grpc_port
        self.depth = depth
        self.recording_name = recording_name
        self.announce = announce
        self.live = live
        self.viewer = None
        self._sink = None

    @classmethod
    def from_args(cls, args: argparse.Namespace, recording_name: str | None = None, required: bool = False,
                  live: bool = True) -> RerunOutput | None:
        """The output :func:`add_rerun_options` asked for; when neither ``--rrd`` nor ``--serve`` was given, None
        (or DettaError if ``required``)."""
        if args.rrd is None and not args.serve and not required:
            return None
        return cls(args.rrd, args.serve, args.serve_port, args.grpc_port, args.rrd_depth, recording_name, live=live)

    def __enter__(self) -> RerunOutput:
        from detta_studio.viz.rerun_sink import RerunConfig, RerunSink
        from detta_studio.viz.rerun_viewer import RerunWebViewer

        if self.serve:
            self.viewer = RerunWebViewer(self.serve_port, self.grpc_port).start()
            self.announce(f"Rerun web viewer: {self.viewer.url}")
        config = RerunConfig(depth=self.depth)
        if self.viewer is not None and self.live:
            config = replace(config, flush_interval_s=LIVE_FLUSH_S)
        try:
            self._sink = RerunSink.open(self.rrd, self.viewer.grpc_url if self.viewer else None, config, self.recording_name)
        except BaseException:
            self._stop_viewer()
            raise
        return self

    def write(self, result: FrameResult) -> None:
        self._sink.write(result)

    def __exit__(self, exc_type, exc, traceback) -> None:
        if exc_type is not None:
            self._sink.abort()
            self._stop_viewer()
            return
        try:
            self._sink.close()
            if self.rrd is not None:
                self.announce(f"wrote {self.rrd}")
            if self.viewer is not None:
                self._serve_until_interrupted()
        finally:
            self._stop_viewer()

    def _serve_until_interrupted(self) -> None:
        previous = signal.signal(signal.SIGTERM, _end_on_sigterm)
        try:
            self.announce(f"serving the Rerun web viewer at {self.viewer.url} (Ctrl-C to stop)")
            self.viewer.wait()
        except KeyboardInterrupt:
            pass
        finally:
            signal.signal(signal.SIGTERM, previous)

    def _stop_viewer(self) -> None:
        if self.viewer is not None:
            self.viewer.stop()
            self.viewer = None
