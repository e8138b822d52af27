"""Local TCP ports for the viewers' servers: check that one is free, pick a free one, wait until one listens."""

from __future__ import annotations

import socket
import time

from detta_studio.errors import DettaError

LOOPBACK = "127.0.0.1"


def check_port_free(port: int, what: str, host: str = LOOPBACK) -> None:
    """Raises DettaError (``what`` names the option, e.g. ``--port``) when ``host:port`` cannot be bound."""
    if not 0 < port < 65536:
        raise DettaError(f"{what} {port}: not a TCP port (1..65535)")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as servers do: a closed port in TIME_WAIT is free
        try:
            probe.bind((host, port))
        except OSError:
            raise DettaError(f"{what} {port}: port {port} on {host} is in use; pick another one") from None


def free_port(host: str = LOOPBACK) -> int:
    """A port that was free a moment ago (the OS's choice)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind((host, 0))
        return int(probe.getsockname()[1])


def wait_until_listening(port: int, timeout_s: float, alive=lambda: True, host: str = LOOPBACK) -> bool:
    """Polls until something accepts connections on ``host:port``; False after ``timeout_s`` or once ``alive()``
    turns False (the server process died)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and alive():
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as client:
            client.settimeout(0.5)
            if client.connect_ex((host, port)) == 0:
                return True
        time.sleep(0.05)
    return False
