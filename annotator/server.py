"""Running the annotation app: bind a socket (loopback by default), say where, serve until interrupted."""

from __future__ import annotations

import ipaddress
import socket
from collections.abc import Callable

from annotator.app import LOOPBACK_HOSTS, AnnotatorConfig, create_app
from detta_studio.errors import DettaError


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine only (127.0.0.0/8, ::1, localhost)."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def listen(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port`` (port 0 = any free one); DettaError if it cannot be had."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    # IPPROTO_TCP explicitly: asyncio turns Nagle off (TCP_NODELAY) only on sockets that say so, and small responses
    # would otherwise wait up to 40 ms for the client's delayed ACK.
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host.strip("[]"), port))
        sock.listen(128)
    except OSError as error:
        sock.close()
        raise DettaError(f"cannot listen on {host}:{port} ({error.strerror or error}); pass another --port or --host") from None
    return sock


def url_of(sock: socket.socket) -> str:
    host, port = sock.getsockname()[:2]
    return f"http://[{host}]:{port}/" if ":" in host else f"http://{host}:{port}/"


def serve(config: AnnotatorConfig, host: str, port: int, announce: Callable[[str], None]) -> None:
    """Serves ``config`` on ``host:port`` until interrupted; calls ``announce(url)`` once the socket listens.

    On loopback only loopback ``Host`` names are accepted (a guard against DNS rebinding); on any other address
    every name is (the caller chose to expose the tool).
    """
    import uvicorn

    if not is_loopback(host):
        config = AnnotatorConfig(**{**vars(config), "allowed_hosts": None})
    elif host not in LOOPBACK_HOSTS:
        config = AnnotatorConfig(**{**vars(config), "allowed_hosts": (*LOOPBACK_HOSTS, host)})
    app = create_app(config)
    sock = listen(host, port)
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False, lifespan="on"))
    announce(url_of(sock))
    try:
        server.run(sockets=[sock])
    finally:
        sock.close()
        app.state.close()
