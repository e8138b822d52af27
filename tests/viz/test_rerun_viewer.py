"""The Rerun web viewer process: loopback only, analytics off, its real pid tracked and ended, clear errors."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import pytest

from detta_studio.errors import DettaError
from detta_studio.viz.ports import free_port
from detta_studio.viz.rerun_viewer import RerunWebViewer, analytics_off_environment, rerun_binary


def _listening_addresses(port: int) -> set[str]:
    """Local addresses (hex, as /proc/net/tcp writes them) listening on ``port``."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        for line in open(table).read().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.split(":")
            if state == "0A" and int(hex_port, 16) == port:  # 0A = LISTEN
                found.add(address)
    return found


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    status = open(f"/proc/{pid}/stat").read().split()[2] if os.path.exists(f"/proc/{pid}/stat") else "X"
    return status not in ("Z", "X")


def test_viewer_binds_loopback_and_stops_its_real_process(viz_results):
    with RerunWebViewer(web_port=0, grpc_port=0, files=[viz_results]) as viewer:
        pid = viewer.pid
        assert os.readlink(f"/proc/{pid}/exe").endswith("rerun")  # the binary itself, not a Python wrapper
        assert _listening_addresses(viewer.web_port) == {"0100007F"}  # 127.0.0.1 only
        assert _listening_addresses(viewer.grpc_port) == {"0100007F"}
        assert viewer.url.startswith(f"http://127.0.0.1:{viewer.web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A")
    assert not _alive(pid)
    assert not _listening_addresses(viewer.web_port)


def test_port_in_use_is_one_clear_error():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(DettaError, match=f"port {port} on 127.0.0.1 is in use"):
            RerunWebViewer(web_port=port, grpc_port=free_port()).start()


def test_analytics_are_off_for_the_viewer_process(tmp_path):
    result = subprocess.run([str(rerun_binary()), "analytics", "config"], capture_output=True, text=True, timeout=30,
                            env=analytics_off_environment(tmp_path))
    assert '"analytics_enabled": false' in result.stdout


def test_serving_command_ends_the_viewer_on_sigterm(viz_results):
    process = subprocess.Popen([sys.executable, "-m", "detta_studio", "rerun", str(viz_results), "--serve", "--serve-port", "0",
                                "--grpc-port", "0", "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = [process.stdout.readline() for _ in range(2)]
        assert lines[0].startswith("Rerun web viewer: http://127.0.0.1:") and lines[1].startswith("serving the Rerun web viewer")
        children = _children(process.pid)
        assert len(children) == 1
        process.terminate()
        assert process.wait(timeout=20) == 0
        time.sleep(0.5)
        assert not _alive(children[0])
    finally:
        process.kill()


def _children(pid: int) -> list[int]:
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = open(f"/proc/{entry}/stat").read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry))
    return found
