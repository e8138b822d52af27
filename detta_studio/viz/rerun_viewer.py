"""The Rerun web viewer bundled with rerun-sdk, served on 127.0.0.1 by the ``rerun`` CLI.

The Rust binary shipped in the ``rerun_cli`` package runs directly (not the Python wrapper script, whose death can
leave the binary running), in its own process group, so :meth:`RerunWebViewer.stop` ends exactly what it started;
on Linux it also gets SIGTERM if the detta process dies without stopping it.
It serves the viewer page on ``web_port`` and a gRPC proxy on ``grpc_port`` that SDKs log to and viewers read
from (it keeps the data for viewers that connect later, up to ``server_memory_limit``).

Rerun's usage analytics are off for this process: ``XDG_CONFIG_HOME`` points it to a private folder whose
``rerun/analytics.json`` disables them, leaving the user's own Rerun configuration alone. (The viewer page itself,
running in the browser, still tries to reach rerun.io for fonts and telemetry; it works without them.)
"""

from __future__ import annotations

import ctypes
import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import quote

from detta_studio.errors import DettaError
from detta_studio.viz.ports import LOOPBACK, check_port_free, free_port, wait_until_listening

DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876
START_TIMEOUT_S = 30.0


def rerun_binary() -> Path:
    """The ``rerun`` executable of the installed rerun-sdk."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is None or spec.origin is None:
        raise DettaError("the rerun CLI is not installed (pip install rerun-sdk)")
    binary = Path(spec.origin).parent / "rerun"
    if not binary.is_file():
        raise DettaError(f"{binary}: the rerun CLI binary is missing from the rerun-sdk install")
    return binary


def _end_with_parent() -> None:
    """In the child, before exec (Linux): deliver SIGTERM to it when the thread that started it dies, even by
    SIGKILL, so no viewer outlives its detta process."""
    PR_SET_PDEATHSIG = 1
    ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def analytics_off_environment(config_home: Path) -> dict[str, str]:
    """The current environment with Rerun's analytics disabled through a private config in ``config_home``."""
    folder = config_home / "rerun"
    folder.mkdir(parents=True, exist_ok=True)
    config = {
        "analytics_enabled": False,
        "analytics_id": "detta-analytics-off",
        "metadata": {},
        "config_file_path": str(folder / "analytics.json"),
        "data_dir_path": str(config_home / "analytics-data"),
    }
    (folder / "analytics.json").write_text(json.dumps(config))
    return {**os.environ, "XDG_CONFIG_HOME": str(config_home), "RUST_LOG": os.environ.get("RUST_LOG", "warn")}


class RerunWebViewer:
    """One ``rerun --serve-web`` process on 127.0.0.1. ``files``: recordings (.rrd, .mcap, …) it loads at start;
    without files it waits for an SDK to log to :attr:`grpc_url`. Ports of 0 pick free ones.

    Use as a context manager, or :meth:`start` / :meth:`stop`.
    """

    def __init__(self, web_port: int = DEFAULT_WEB_PORT, grpc_port: int = DEFAULT_GRPC_PORT,
                 files: Sequence[str | os.PathLike] = (), server_memory_limit: str = "1GiB") -> None:
        self.web_port = int(web_port)
        self.grpc_port = int(grpc_port)
        self.files = [Path(f) for f in files]
        self.server_memory_limit = server_memory_limit
        self._process: subprocess.Popen | None = None
        self._scratch: Path | None = None

    @property
    def url(self) -> str:
        """The viewer page, already pointed at the gRPC proxy."""
        return f"http://{LOOPBACK}:{self.web_port}/?url={quote(self.grpc_url, safe='')}"

    @property
    def grpc_url(self) -> str:
        return f"rerun+http://{LOOPBACK}:{self.grpc_port}/proxy"

    @property
    def pid(self) -> int | None:
        """Process id of the rerun binary (the process that listens)."""
        return None if self._process is None else self._process.pid

    def start(self) -> RerunWebViewer:
        """Starts the process and waits until both ports listen; DettaError when a port is taken or it fails."""
        for path in self.files:
            if not path.is_file():
                raise DettaError(f"{path}: no such file")
        self.web_port = self.web_port or free_port()
        self.grpc_port = self.grpc_port or free_port()
        check_port_free(self.web_port, "web viewer port")
        check_port_free(self.grpc_port, "Rerun gRPC port")
        self._scratch = Path(tempfile.mkdtemp(prefix="detta-rerun-"))
        log = open(self._scratch / "rerun.log", "wb")
        command = [str(rerun_binary()), "--serve-web", "--bind", LOOPBACK, "--port", str(self.grpc_port),
                   "--web-viewer-port", str(self.web_port), "--server-memory-limit", self.server_memory_limit,
                   *map(str, self.files)]
        self._process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                         env=analytics_off_environment(self._scratch / "config"), start_new_session=True,
                                         preexec_fn=_end_with_parent if sys.platform.startswith("linux") else None)
        log.close()
        alive = lambda: self._process is not None and self._process.poll() is None  # noqa: E731
        if not (wait_until_listening(self.grpc_port, START_TIMEOUT_S, alive)
                and wait_until_listening(self.web_port, START_TIMEOUT_S, alive)):
            message = self._last_log_line()
            self.stop()
            raise DettaError(f"the Rerun web viewer did not start: {message}")
        return self

    def _last_log_line(self) -> str:
        lines = (self._scratch / "rerun.log").read_text(errors="replace").strip().splitlines() if self._scratch else []
        return lines[-1] if lines else "no output"

    def wait(self) -> None:
        """Blocks until the process ends (or the caller is interrupted)."""
        if self._process is not None:
            self._process.wait()

    def stop(self) -> None:
        """Ends the process group it started (SIGTERM, then SIGKILL after 5 s) and removes its scratch folder."""
        process, self._process = self._process, None
        if process is not None and process.poll() is None:
            try:
                os.killpg(process.pid, signal.SIGTERM)
                process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
            except ProcessLookupError:
                pass
        if self._scratch is not None:
            shutil.rmtree(self._scratch, ignore_errors=True)
            self._scratch = None

    def __enter__(self) -> RerunWebViewer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
