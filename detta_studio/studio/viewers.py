"""The tools the studio opens a recording in, each a ``detta`` subcommand run as a child process on free loopback
ports: the annotation tool (``detta annotate``), the Rerun web viewer (``detta rerun --serve``) and the viser app
(``detta view``). One process per (tool, recording, results); asking again returns the running one. Every child
is ended (SIGTERM, then SIGKILL) when the studio stops.
"""

from __future__ import annotations

import contextlib
import shutil
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

from detta_studio.errors import DettaError
from detta_studio.viz.ports import LOOPBACK, free_port, wait_until_listening
from detta_studio.viz.rerun_viewer import RerunWebViewer

TOOLS = ("annotate", "rerun", "view")
START_TIMEOUT_S = 120.0
"""How long a tool may take to listen (the Rerun viewer and viser load the recording first)."""


@dataclass
class ToolProcess:
    """One running tool: its process, the URL to open, and the log file of its output."""

    tool: str
    process: subprocess.Popen
    url: str
    log: Path

    def alive(self) -> bool:
        return self.process.poll() is None

    def last_line(self) -> str:
        lines = self.log.read_text(errors="replace").strip().splitlines() if self.log.is_file() else []
        return lines[-1] if lines else "no output"

    def stop(self) -> None:
        if self.alive():
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def tool_command(tool: str, recording: Path, results: Path | None) -> tuple[list[str], int, str]:
    """(arguments after ``detta``, the port to wait for, the URL to open) for one tool on free ports."""
    port = free_port()
    if tool == "annotate":
        args = ["annotate", str(recording), "--port", str(port)] + (["--results", str(results)] if results else [])
        return args, port, f"http://{LOOPBACK}:{port}/"
    if tool == "view":
        args = ["view", str(recording), "--port", str(port)] + (["--results", str(results)] if results else [])
        return args, port, f"http://{LOOPBACK}:{port}/"
    if tool == "rerun":
        grpc_port = free_port()
        args = ["rerun", str(results or recording), "--serve", "--serve-port", str(port), "--grpc-port", str(grpc_port),
                "--no-progress"]
        return args, port, RerunWebViewer(port, grpc_port).url
    raise DettaError(f"unknown tool {tool!r} (choose from {', '.join(TOOLS)})")


class ToolLauncher:
    """Starts and remembers the tools' processes."""

    def __init__(self) -> None:
        self._scratch = Path(tempfile.mkdtemp(prefix="detta-studio-"))
        self._running: dict[tuple[str, str, str], ToolProcess] = {}
        self._lock = threading.Lock()

    def open(self, tool: str, recording: Path, results: Path | None = None) -> ToolProcess:
        """The running tool on ``recording`` (and ``results``), started if needed; waits until it listens.
        DettaError with the tool's last output line if it fails to start."""
        key = (tool, str(recording), str(results or ""))
        with self._lock:
            running = self._running.get(key)
            if running is not None and running.alive():
                return running
            args, port, url = tool_command(tool, recording, results)
            log = self._scratch / f"{tool}-{port}.log"
            with open(log, "wb") as output:
                process = subprocess.Popen([sys.executable, "-m", "detta_studio", *args], stdin=subprocess.DEVNULL,
                                           stdout=output, stderr=subprocess.STDOUT)
            started = ToolProcess(tool, process, url, log)
            if not wait_until_listening(port, START_TIMEOUT_S, started.alive):
                started.stop()
                raise DettaError(f"detta {tool} did not start: {started.last_line()}")
            self._running[key] = started
            return started

    def running(self) -> list[dict]:
        return [{"tool": p.tool, "recording": Path(key[1]).name, "results": Path(key[2]).name if key[2] else None,
                 "url": p.url, "pid": p.process.pid}
                for key, p in self._running.items() if p.alive()]

    def close(self) -> None:
        """Ends every tool it started and removes the logs."""
        with self._lock:
            for process in self._running.values():
                process.stop()
            self._running.clear()
        with contextlib.suppress(OSError):
            shutil.rmtree(self._scratch)
