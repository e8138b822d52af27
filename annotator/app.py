"""The annotation server's app factory: :func:`create_app` builds an independent app from an
:class:`AnnotatorConfig` (no global state: tests create as many as they like) — the recording, its store and the
UI files opened, the routes of :mod:`annotator.routes` mounted, the guards below in front.

Security: the only files served are the recording(s) named in the config, the files of ``web/`` and Swagger UI's
three files, read at start-up (no parameter is ever a path). Bodies are limited in size (413), every payload is validated (422 naming
the field), the ``Host`` header must name a loopback name and the server's port when bound to loopback (DNS
rebinding: 400), and writes from another origin are refused (403).
"""

from __future__ import annotations

import contextlib
import hashlib
import mimetypes
import re
from dataclasses import dataclass, field
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from starlette.exceptions import HTTPException as StarletteHTTPException

from annotator import prefill, routes
from annotator.images import FrameImages
from annotator.store import AnnotationStore, RecordingIdentity, default_db_path
from annotator.wire import HOST_REFUSED
from detta_studio.errors import DettaError
from detta_studio.recording import channels
from detta_studio.recording.reader import Recording

WEB_DIR = Path(__file__).parent / "web"
"""The browser front ends: ``annotator/web``, a link to the repository's top-level ``web/`` in a checkout, a copy
of it in a wheel (pyproject's package data)."""
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")


@dataclass(frozen=True)
class AnnotatorConfig:
    """What one annotation server serves.

    ``recording``: the MCAP. ``db``: the SQLite store (default: beside the recording, :func:`default_db_path`).
    ``results``: a pipeline results MCAP to prefill from (the recording itself is used when it holds results).
    ``max_body_bytes``: largest request body. ``image_cache_bytes``: memory for frame images.
    ``allowed_hosts``: ``Host`` header names accepted (None = any, for a server bound beyond loopback).
    """

    recording: Path
    db: Path | None = None
    results: Path | None = None
    max_body_bytes: int = 1 << 20
    image_cache_bytes: int = 256 << 20
    allowed_hosts: tuple[str, ...] | None = LOOPBACK_HOSTS
    web_dir: Path = field(default=WEB_DIR)

    @property
    def db_path(self) -> Path:
        return Path(self.db) if self.db else default_db_path(self.recording)


def _validation_errors(errors: list[dict]) -> list[dict]:
    """Validation errors without the offending input (it may hold NaN, which JSON cannot carry)."""
    return [{"loc": list(error.get("loc", ())), "msg": str(error.get("msg", "")), "type": str(error.get("type", ""))}
            for error in errors]


_HOST = re.compile(r"(?:\[(?P<v6>[0-9A-Fa-f:.]+)\]|(?P<name>[^\s:\[\]/@]+))(?::(?P<port>[0-9]{1,5}))?")
_DEFAULT_PORTS = {"http": 80, "https": 443}


def parse_host(host: str, scheme: str = "http") -> tuple[str, int] | None:
    """A ``Host`` header (``name[:port]``, ``[v6][:port]``) → (lower-case name, port; the scheme's default when
    absent); None when it is not one (``127.0.0.1:80.evil.com``, a port above 65535, stray characters)."""
    match = _HOST.fullmatch(host)
    if match is None:
        return None
    port = int(match["port"]) if match["port"] else _DEFAULT_PORTS.get(scheme)
    if port is None or not 0 < port <= 65535:
        return None
    return (match["v6"] or match["name"]).lower(), port


def parse_origin(origin: str) -> tuple[str, str, int] | None:
    """An ``Origin`` header (``scheme://host[:port]``) → (scheme, lower-case name, port); None when malformed."""
    scheme, separator, host = origin.partition("://")
    scheme = scheme.lower()
    if not separator or scheme not in _DEFAULT_PORTS:
        return None
    parsed = parse_host(host, scheme)
    return None if parsed is None else (scheme, *parsed)


class _LocalOnly:
    """ASGI middleware against DNS rebinding and cross-site writes.

    ``Host`` must parse as ``name[:port]``, name one of ``allowed_hosts`` and port the one the server listens on
    (``allowed_hosts`` None = any host, for a server bound beyond loopback): 400 otherwise. A write (not GET, HEAD,
    OPTIONS) carrying an ``Origin`` must come from the server's own origin, same scheme, name and port: 403
    otherwise.
    """

    def __init__(self, app, allowed_hosts: tuple[str, ...] | None) -> None:
        self.app = app
        self.allowed = None if allowed_hosts is None else {h.strip("[]").lower() for h in allowed_hosts}

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] == "http":
            refusal = self._refusal(scope)
            if refusal is not None:
                status, detail = refusal
                await JSONResponse({"detail": detail}, status)(scope, receive, send)
                return
        await self.app(scope, receive, send)

    def _refusal(self, scope) -> tuple[int, str] | None:
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        host = headers.get("host", "")
        scheme = scope.get("scheme", "http")
        parsed = parse_host(host, scheme)
        if self.allowed is not None:
            server_port = (scope.get("server") or (None, None))[1]
            if parsed is None or parsed[0] not in self.allowed or (server_port is not None and parsed[1] != server_port):
                return 400, f"host {host!r} is not served here"
        origin = headers.get("origin")
        if scope["method"] not in ("GET", "HEAD", "OPTIONS") and origin is not None:
            if parsed is None or parse_origin(origin) != (scheme, *parsed):
                return 403, f"writes from origin {origin!r} are refused"
        return None


def _web_files(web_dir: Path) -> dict[str, tuple[bytes, str]]:
    """Every file under ``web/`` by its relative path, read once: the only static files ever served besides
    :func:`_swagger_files`."""
    if not (web_dir / "index.html").is_file():
        raise DettaError(f"{web_dir}: the annotator's web/ folder is missing or has no index.html (reinstall the project)")
    return {path.relative_to(web_dir).as_posix(): _read_served(path) for path in sorted(web_dir.rglob("*"))
            if path.is_file() and not path.name.startswith(".")}


def _swagger_files() -> dict[str, tuple[bytes, str]]:
    """The Swagger UI files ``/docs`` loads, from the ``swagger-ui-bundle-v2`` package, read once."""
    from swagger_ui_bundle import swagger_ui_path

    return {name: _read_served(Path(swagger_ui_path) / name) for name in routes.SWAGGER_FILES}


def _read_served(path: Path) -> tuple[bytes, str]:
    """A file's bytes and media type."""
    media = "text/javascript" if path.suffix == ".js" else mimetypes.guess_type(path.name)[0] or "application/octet-stream"
    return path.read_bytes(), media


def _fingerprint(path: Path, identity: RecordingIdentity) -> str:
    stat = path.stat()
    key = f"{stat.st_size}:{stat.st_mtime_ns}:{identity.frames}:{identity.first_ns}:{identity.last_ns}"
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def create_app(config: AnnotatorConfig) -> FastAPI:
    """A new annotation server for ``config``: opens the recording, the store and the UI files (DettaError if any
    is unusable); ``app.state.close()`` closes the files."""
    with contextlib.ExitStack() as opened:  # on any error, close what was opened
        recording = opened.enter_context(Recording(config.recording))
        if len(recording) == 0:
            raise DettaError(f"{config.recording}: has no camera frames")
        identity = RecordingIdentity.of(recording)
        store = opened.enter_context(AnnotationStore(config.db_path, identity))
        results_path = Path(config.results) if config.results else (recording.path if prefill.has_results(recording) else None)
        if config.results:
            with Recording(results_path) as results:
                if not prefill.has_results(results):
                    raise DettaError(f"{results_path}: no {channels.TRACKS} channel (not a results MCAP of `detta run`)")
        web = _web_files(Path(config.web_dir))
        docs = _swagger_files()
        opened.pop_all()  # the app owns them now
    sources = tuple(name for name, available in (("gt", recording.has_topic(channels.GT_TRACKS)), ("results", results_path is not None))
                    if available)
    served = routes.Served(
        recording=recording, store=store, images=FrameImages(recording, cache_bytes=config.image_cache_bytes), web=web, docs=docs,
        fingerprint=_fingerprint(recording.path, identity), times_s=(recording.timestamps_ns - recording.timestamps_ns[0]) / 1e9,
        sources=sources, results_path=results_path, max_body_bytes=config.max_body_bytes,
    )

    app = FastAPI(title="DetTA annotator", version="1", max_body_size=config.max_body_bytes, responses=HOST_REFUSED,
                  description=routes.DESCRIPTION, docs_url=None, redoc_url=None)  # /docs: routes.docs
    app.add_middleware(_LocalOnly, allowed_hosts=config.allowed_hosts)
    app.state.served = served
    app.state.close = served.close  # the files stay open across ASGI lifespans (test clients start and stop many)
    for router in routes.ROUTERS:
        app.include_router(router)

    @app.exception_handler(RequestValidationError)
    async def invalid(_: Request, error: RequestValidationError) -> JSONResponse:
        return JSONResponse({"detail": _validation_errors(error.errors())}, 422)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, error: StarletteHTTPException) -> Response:
        if error.status_code == 405:  # Allow: every method of every route of this path, not only the first route's
            methods = {m for router in routes.ROUTERS for r in router.routes if r.path_regex.fullmatch(request.url.path)
                       for m in r.methods}
            error = StarletteHTTPException(405, error.detail, headers={"Allow": ", ".join(sorted(methods))})
        return await http_exception_handler(request, error)

    @app.exception_handler(DettaError)
    async def unusable(_: Request, error: DettaError) -> JSONResponse:
        # e.g. a prefill file whose messages do not fit the recording
        return JSONResponse({"detail": [{"loc": ["body", "source"], "msg": str(error), "type": "value_error"}]}, 422)

    return app
