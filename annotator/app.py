"""The annotation server: a REST API over one recording and its annotation store, and the static UI of ``web/``.

:func:`create_app` builds an independent app from an :class:`AnnotatorConfig` (no global state: tests create as
many as they like). The contract (OpenAPI at ``/openapi.json``, browsable at ``/docs``):

* ``GET /api/recording`` — frames, size, fps, annotated counts, prefill sources, interpolation methods.
* ``GET /api/frames/{i}/image`` — the frame as the recording holds it (JPEG/PNG bytes, never re-encoded).
* ``GET /api/frames/{i}/annotations`` · ``GET /api/annotations?first=&last=`` — rows of a frame or a range.
* ``PUT /api/frames/{i}/annotations/{track_id}`` — box ``[x, y, w, h]`` px, ``head_yaw_deg`` or null, ``joints``
  8 × ``[x, y, v]`` or null, ``version`` (the one last seen; null = the row must not exist yet). Returns the stored
  row with its new version; a stale version gets 409 with the current row.
* ``DELETE /api/frames/{i}/annotations/{track_id}?version=`` — likewise.
* ``GET /api/tracks`` (progress per track) · ``GET /api/tracks/{id}/annotations`` ·
  ``POST /api/tracks/{id}/relabel`` (change id, split, merge) · ``POST /api/tracks/{id}/interpolate`` ·
  ``DELETE /api/tracks/{id}``.
* ``POST /api/prefill`` (from the recording's ground truth or a pipeline's results) ·
  ``POST /api/undo`` · ``POST /api/redo`` (per client: header ``X-Detta-Client``) · ``GET /api/actions``.

Security: the only files served are the recording(s) named in the config and the files of ``web/`` listed at
start-up (no parameter is ever a path). Bodies are limited in size (413), every payload is validated (422 naming
the field), the ``Host`` header must be a loopback name when bound to loopback (DNS rebinding), and writes from
another origin are refused (403).
"""

from __future__ import annotations

import contextlib
import hashlib
import mimetypes
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Literal

from fastapi import FastAPI, Header, HTTPException, Path as PathParam, Query, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, Strict, StrictBool
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match, Route

from annotator import interpolate, prefill
from annotator.images import FrameImages
from annotator.model import MAX_TRACK_ID, Annotation, check, normalise
from annotator.store import ActionResult, AnnotationStore, RecordingIdentity, TrackConflict, VersionConflict, default_db_path
from detta_studio.errors import DettaError
from detta_studio.recording import channels
from detta_studio.recording.reader import Recording
from detta_studio.types import JOINT_NAMES, SKELETON_EDGES

WEB_DIR = Path(__file__).resolve().parents[1] / "web"
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
MAX_RANGE_FRAMES = 2000
"""Most frames one ``GET /api/annotations`` may span."""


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


# -- wire types ---------------------------------------------------------------------------------------------------
def _integral_as_int(value: object) -> object:
    """A JSON number with no fraction (``5.0``) as the integer it is (JSON Schema's ``integer`` includes it)."""
    return int(value) if isinstance(value, float) and value.is_integer() else value


AS_JSON_INTEGER = BeforeValidator(_integral_as_int)
"""Last in an ``Annotated[int, Strict(), Field(...), AS_JSON_INTEGER]``: an integer as JSON Schema means it (5 or
5.0, never "5" nor true). After the Field, so that its bounds stay in the schema."""
Number = Annotated[float, Strict(), Field(allow_inf_nan=False)]
Positive = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
Visibility = Annotated[int, Strict(), Field(ge=0, le=2, description="0 not labelled, 1 occluded, 2 visible"), AS_JSON_INTEGER]
TrackId = Annotated[int, Strict(), Field(ge=0, le=MAX_TRACK_ID), AS_JSON_INTEGER]
FrameNumber = Annotated[int, Strict(), Field(ge=0, le=2**62, description="0-based frame index"), AS_JSON_INTEGER]
Version = Annotated[int, Strict(), Field(ge=0, le=2**62), AS_JSON_INTEGER]
FramePath = Annotated[int, PathParam(ge=0, le=2**62, description="0-based frame index")]
TrackPath = Annotated[int, PathParam(ge=0, le=MAX_TRACK_ID)]
FrameQuery = Annotated[int | None, Query(ge=0, le=2**62)]
Client = Annotated[str, Header(alias="X-Detta-Client", max_length=64, pattern=r"^[A-Za-z0-9_.-]*$",
                               description="who is editing (one id per browser tab): undo/redo act per client")]


class AnnotationIn(BaseModel):
    """One person in one frame, as a client sends it."""

    model_config = ConfigDict(extra="forbid")
    box: tuple[Number, Number, Positive, Positive] = Field(
        description="x, y, w, h in pixels; the box must overlap the image (x < width, y < height, x + w > 0, "
                    "y + h > 0, with the recording's width and height of GET /api/recording), else 422")
    head_yaw_deg: Annotated[float, Strict(), Field(ge=-180, le=180, allow_inf_nan=False)] | None = Field(
        None, description="degrees; 0 = looking at the camera, +90 = towards the image's right, 180 = away")
    joints: Annotated[list[tuple[Number, Number, Visibility]], Field(min_length=8, max_length=8)] | None = Field(
        None, description=f"8 × [x, y, v] in pixels, in the order {', '.join(JOINT_NAMES)}; a labelled joint (v > 0) "
                          "must lie inside the image (0 <= x <= width, 0 <= y <= height), else 422")
    ignore: StrictBool = Field(False, description="not to be scored")
    keyframe: StrictBool = Field(True, description="set by a person (interpolation fills between keyframes)")
    version: Version | None = Field(None, description="the version last seen; null = the row must not exist yet")


class AnnotationOut(BaseModel):
    frame: int
    track_id: int
    box: list[float]
    head_yaw_deg: float | None
    # [x, y, v] as a plain list, not a tuple: schemathesis 4.32 cannot validate responses whose tuples (prefixItems)
    # sit inside an anyOf.
    joints: list[Annotated[list[float | int], Field(min_length=3, max_length=3)]] | None = Field(
        description="8 × [x, y, v]: pixels and the visibility code (0, 1, 2)")
    ignore: bool
    keyframe: bool
    source: str
    version: int


class RowConflictOut(BaseModel):
    detail: str
    current: AnnotationOut | None = Field(description="the row as it is now (null = it does not exist)")


class ActionConflictOut(BaseModel):
    detail: str
    rows: list[AnnotationOut] = Field(description="the changed rows as they are now (deleted ones are left out)")
    frames: list[int] = Field(description="frames holding the changed rows")


class TrackConflictOut(BaseModel):
    detail: str
    frames: list[int]


class AnnotationsOut(BaseModel):
    annotations: list[AnnotationOut]


class DeletedOut(BaseModel):
    deleted: AnnotationOut


class ActionOut(BaseModel):
    action: int = Field(description="id of the action (0 = nothing was done)")
    label: str
    changed: int = Field(description="rows written or deleted")
    frames: list[int] = Field(description="frames that changed")


class PrefillOut(ActionOut):
    skipped: int = Field(description="rows not added because the frame already has that track")


class RelabelIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    to_track_id: TrackId = Field(description="the new id; not the track's own id (422)")
    first: FrameNumber = 0
    last: FrameNumber | None = Field(None, description="last frame (inclusive); null = to the end")


class InterpolateIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    method: Literal[tuple(interpolate.INTERPOLATORS)] = "linear"  # type: ignore[valid-type]  # the registered names
    first: FrameNumber = 0
    last: FrameNumber | None = Field(None, description="last frame (inclusive); null = to the end")


class PrefillIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    source: Literal["gt", "results"]
    id_offset: Annotated[int, Strict(), Field(ge=0, le=MAX_TRACK_ID), AS_JSON_INTEGER] = Field(
        0, description="added to every prefilled track id (keeps them apart from ids already in use); 422 when "
                       f"the source's largest id plus the offset exceeds {MAX_TRACK_ID}")


class TrackOut(BaseModel):
    track_id: int
    frames: int
    keyframes: int
    heads: int
    skeletons: int
    complete_skeletons: int
    first_frame: int
    last_frame: int


class TracksOut(BaseModel):
    tracks: list[TrackOut]
    next_track_id: int


class RecordingOut(BaseModel):
    name: str
    fingerprint: str = Field(description="changes when the recording file changes (a cache key for images)")
    frames: int
    width: int
    height: int
    fps: float
    duration_s: float
    joint_names: list[str]
    skeleton_edges: list[list[int]]
    annotated: dict[str, int]
    prefill_sources: list[str]
    interpolation_methods: list[str]
    max_body_bytes: int


class ActionsOut(BaseModel):
    actions: list[dict]


class DetailOut(BaseModel):
    detail: str


class ValidationProblemOut(BaseModel):
    loc: list[str | int] = Field(description="where: body/query/path/header, then field names and indices")
    msg: str
    type: str = Field(description="value_error for the rules stated in the operation's 422 description")


class ValidationErrorOut(BaseModel):
    detail: list[ValidationProblemOut]


def _invalid(rules: str = "") -> dict:
    """The documented 422 response of an operation: schema violations, and ``rules`` it checks beyond the schema."""
    text = "a parameter or the body does not fit the schema" + (f"; or {rules}" if rules else "")
    return {422: {"model": ValidationErrorOut, "description": text}}


HOST_REFUSED = {400: {"model": DetailOut, "description": "the Host header does not name this server (name and port), "
                                                         "or the body is not UTF-8"}}
WRITE_REFUSED = {403: {"model": DetailOut, "description": "the Origin header is not this server's own origin"},
                 413: {"model": DetailOut, "description": "the body is larger than max_body_bytes of GET /api/recording"}}
NO_FRAME = {404: {"model": DetailOut, "description": "no such frame"}}


def _out(row: Annotation) -> dict:
    return row.to_json()


def _action_out(result: ActionResult) -> dict:
    return {"action": result.action, "label": result.label, "changed": len(result.rows),
            "frames": sorted({frame for frame, _ in result.rows})}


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
    """Every file under ``web/`` by its relative path, read once: the only static files ever served."""
    if not (web_dir / "index.html").is_file():
        raise DettaError(f"{web_dir}: the annotator's web/ folder is missing (install the project with pip install -e .)")
    files = {}
    for path in sorted(web_dir.rglob("*")):
        if path.is_file() and not path.name.startswith("."):
            media = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
            if path.suffix == ".js":
                media = "text/javascript"
            files[path.relative_to(web_dir).as_posix()] = (path.read_bytes(), media)
    return files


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
        opened.pop_all()  # the app owns them now
    images = FrameImages(recording, cache_bytes=config.image_cache_bytes)
    info = recording.info
    width, height, frames = info.width, info.height, info.frame_count
    times_s = (recording.timestamps_ns - recording.timestamps_ns[0]) / 1e9
    fingerprint = _fingerprint(recording.path, identity)
    sources = [name for name, available in (("gt", recording.has_topic(channels.GT_TRACKS)), ("results", results_path is not None)) if available]

    def close() -> None:
        store.close()
        recording.close()

    app = FastAPI(title="DetTA annotator", version="1", max_body_size=config.max_body_bytes, responses=HOST_REFUSED,
                  description=__doc__.split("\n\n")[0])
    app.add_middleware(_LocalOnly, allowed_hosts=config.allowed_hosts)
    app.state.close = close  # the files stay open across ASGI lifespans (test clients start and stop many)

    @app.exception_handler(RequestValidationError)
    async def invalid(_: Request, error: RequestValidationError) -> JSONResponse:
        return JSONResponse({"detail": _validation_errors(error.errors())}, 422)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, error: StarletteHTTPException) -> Response:
        if error.status_code == 405:  # Allow: every method of every route of this path, not only the first route's
            methods = {m for r in app.router.routes if isinstance(r, Route) and r.matches(request.scope)[0] != Match.NONE
                       for m in r.methods or ()}
            error = StarletteHTTPException(405, error.detail, headers={"Allow": ", ".join(sorted(methods))})
        return await http_exception_handler(request, error)

    @app.exception_handler(DettaError)
    async def unusable(_: Request, error: DettaError) -> JSONResponse:
        # e.g. a prefill file whose messages do not fit the recording
        return JSONResponse({"detail": [{"loc": ["body", "source"], "msg": str(error), "type": "value_error"}]}, 422)

    def frame_index(frame: int) -> int:
        if not 0 <= frame < frames:
            raise HTTPException(404, f"frame {frame} out of range (0..{frames - 1})")
        return frame

    def semantic_check(row: Annotation) -> Annotation:
        problems = check(row, width, height, frames)
        if problems:
            detail = [{"loc": ["body", *p.loc], "msg": p.message, "type": "value_error"} for p in problems]
            raise HTTPException(422, detail)
        return normalise(row)

    def row_conflict(error: VersionConflict) -> JSONResponse:
        current = next(iter(error.rows.values()))
        return JSONResponse({"detail": str(error), "current": None if current is None else _out(current)}, 409)

    def action_conflict(error: VersionConflict) -> JSONResponse:
        rows = [_out(r) for r in error.rows.values() if r is not None]
        return JSONResponse({"detail": str(error), "rows": rows, "frames": sorted({f for f, _ in error.rows})}, 409)

    # -- the UI ---------------------------------------------------------------------------------------------------
    @app.get("/", include_in_schema=False)
    def index() -> Response:
        data, media = web["index.html"]
        return Response(data, media_type=media, headers={"Cache-Control": "no-cache"})

    @app.get("/static/{name:path}", include_in_schema=False)
    def static(name: str) -> Response:
        if name not in web:
            raise HTTPException(404, "no such file")
        data, media = web[name]
        return Response(data, media_type=media, headers={"Cache-Control": "no-cache"})

    # -- the recording --------------------------------------------------------------------------------------------
    @app.get("/api/recording", response_model=RecordingOut)
    def get_recording() -> dict:
        return {
            "name": recording.path.name, "fingerprint": fingerprint, "frames": frames, "width": width, "height": height,
            "fps": info.fps, "duration_s": info.duration_s, "joint_names": list(JOINT_NAMES),
            "skeleton_edges": [list(e) for e in SKELETON_EDGES], "annotated": store.counts(),
            "prefill_sources": sources, "interpolation_methods": list(interpolate.INTERPOLATORS),
            "max_body_bytes": config.max_body_bytes,
        }

    @app.get("/api/frames/{frame}/image", response_class=Response,
             responses={200: {"content": {"image/jpeg": {}, "image/png": {}}}, **NO_FRAME, **_invalid()})
    def get_image(frame: FramePath, rec: Annotated[str | None, Query(max_length=64, description="the recording's fingerprint")] = None) -> Response:
        data, media = images.get(frame_index(frame))
        cache = "private, max-age=31536000, immutable" if rec == fingerprint else "no-cache"
        return Response(data, media_type=media, headers={"Cache-Control": cache, "ETag": f'"{fingerprint}-{frame}"'})

    # -- rows -----------------------------------------------------------------------------------------------------
    @app.get("/api/frames/{frame}/annotations", response_model=AnnotationsOut, responses={**NO_FRAME, **_invalid()})
    def get_frame(frame: FramePath) -> dict:
        return {"annotations": [_out(r) for r in store.frame(frame_index(frame))]}

    @app.get("/api/annotations", response_model=AnnotationsOut,
             responses=_invalid(f"last is before first or more than {MAX_RANGE_FRAMES} frames after it"))
    def get_range(first: FrameQuery = 0,
                  last: Annotated[int | None, Query(ge=0, le=2**62, description=f"default: first + {MAX_RANGE_FRAMES - 1}")] = None) -> dict:
        first = first or 0
        last = first + MAX_RANGE_FRAMES - 1 if last is None else last
        if last < first or last - first >= MAX_RANGE_FRAMES:
            raise HTTPException(422, [{"loc": ["query", "last"], "msg": f"last must be in first..first+{MAX_RANGE_FRAMES - 1}",
                                       "type": "value_error"}])
        return {"annotations": [_out(r) for r in store.frames(first, last)]}

    @app.put("/api/frames/{frame}/annotations/{track_id}", response_model=AnnotationOut,
             responses={**NO_FRAME, 409: {"model": RowConflictOut}, **WRITE_REFUSED,
                        **_invalid("the box or a joint breaks a rule of the body's description (outside the image)")})
    def put_row(frame: FramePath, track_id: TrackPath, body: AnnotationIn, client: Client = "") -> dict | JSONResponse:
        frame_index(frame)
        row = semantic_check(Annotation(
            frame=frame, track_id=track_id, box=body.box, head_yaw_deg=body.head_yaw_deg,
            joints=None if body.joints is None else tuple(tuple(j) for j in body.joints),
            ignore=body.ignore, keyframe=body.keyframe, source="manual",
        ))
        try:
            return _out(store.put(row, body.version, client))
        except VersionConflict as error:
            return row_conflict(error)

    @app.delete("/api/frames/{frame}/annotations/{track_id}", response_model=DeletedOut,
                responses={**NO_FRAME, 409: {"model": RowConflictOut}, **WRITE_REFUSED, **_invalid()})
    def delete_row(frame: FramePath, track_id: TrackPath, version: Annotated[int, Query(ge=0, le=2**62)], client: Client = "") -> dict | JSONResponse:
        frame_index(frame)
        try:
            return {"deleted": _out(store.delete(frame, track_id, version, client))}
        except VersionConflict as error:
            return row_conflict(error)

    # -- tracks ---------------------------------------------------------------------------------------------------
    @app.get("/api/tracks", response_model=TracksOut)
    def get_tracks() -> dict:
        return {"tracks": [vars(t) for t in store.tracks()], "next_track_id": store.counts()["next_track_id"]}

    @app.get("/api/tracks/{track_id}/annotations", response_model=AnnotationsOut, responses=_invalid())
    def get_track(track_id: TrackPath) -> dict:
        return {"annotations": [_out(r) for r in store.track(track_id)]}

    @app.post("/api/tracks/{track_id}/relabel", response_model=ActionOut,
              responses={409: {"model": TrackConflictOut}, **WRITE_REFUSED, **_invalid("to_track_id is the track's own id")})
    def relabel(track_id: TrackPath, body: RelabelIn, client: Client = "") -> dict | JSONResponse:
        if body.to_track_id == track_id:
            raise HTTPException(422, [{"loc": ["body", "to_track_id"], "msg": "is the track's own id", "type": "value_error"}])
        last = frames - 1 if body.last is None else body.last
        try:
            return _action_out(store.relabel(track_id, body.to_track_id, body.first, last, client))
        except TrackConflict as error:
            return JSONResponse({"detail": str(error), "frames": error.frames}, 409)

    @app.post("/api/tracks/{track_id}/interpolate", response_model=ActionOut, responses={**WRITE_REFUSED, **_invalid()})
    def interpolate_track(track_id: TrackPath, body: InterpolateIn, client: Client = "") -> dict:
        last = frames - 1 if body.last is None else body.last
        filled = interpolate.fill(store.track(track_id), body.method, times_s, body.first, last)
        label = f"{body.method} interpolation of track {track_id}"
        return _action_out(store.replace_rows(filled, keep_keyframes=True, client=client, label=label))

    @app.delete("/api/tracks/{track_id}", response_model=ActionOut, responses={**WRITE_REFUSED, **_invalid()})
    def delete_track(track_id: TrackPath, first: FrameQuery = 0, last: FrameQuery = None, client: Client = "") -> dict:
        return _action_out(store.delete_track(track_id, first or 0, frames - 1 if last is None else last, client))

    # -- prefill, undo, redo, the log -----------------------------------------------------------------------------
    @app.post("/api/prefill", response_model=PrefillOut, responses={
        404: {"model": DetailOut, "description": "no such source"}, **WRITE_REFUSED,
        **_invalid(f"the source's largest track id plus id_offset exceeds {MAX_TRACK_ID}, or the source's rows do not "
                   "fit the recording")})
    def prefill_rows(body: PrefillIn, client: Client = "") -> dict:
        if body.source not in sources:
            raise HTTPException(404, f"no {body.source!r} source for this recording (available: {', '.join(sources) or 'none'})")
        with Recording(recording.path) as own:
            if body.source == "gt":
                rows = prefill.ground_truth_rows(own)
            else:
                with Recording(results_path) as results:
                    rows = prefill.result_rows(results, own)
        if rows and max(r.track_id for r in rows) + body.id_offset > MAX_TRACK_ID:
            raise HTTPException(422, [{"loc": ["body", "id_offset"], "msg": f"track ids would exceed {MAX_TRACK_ID}", "type": "value_error"}])
        shifted = [replace(r, track_id=r.track_id + body.id_offset) for r in rows]
        result = store.add(shifted, client, f"prefill from {body.source} ({len(rows)} rows, ids +{body.id_offset})")
        return {**_action_out(result), "skipped": len(rows) - len(result.rows)}

    @app.post("/api/undo", response_model=ActionOut, responses={409: {"model": ActionConflictOut}, **WRITE_REFUSED, **_invalid()})
    def undo(client: Client = "") -> dict | JSONResponse:
        try:
            return _action_out(store.undo(client))
        except VersionConflict as error:
            return action_conflict(error)

    @app.post("/api/redo", response_model=ActionOut, responses={409: {"model": ActionConflictOut}, **WRITE_REFUSED, **_invalid()})
    def redo(client: Client = "") -> dict | JSONResponse:
        try:
            return _action_out(store.redo(client))
        except VersionConflict as error:
            return action_conflict(error)

    @app.get("/api/actions", response_model=ActionsOut, responses=_invalid())
    def get_actions(limit: Annotated[int, Query(ge=1, le=1000)] = 50) -> dict:
        return {"actions": store.actions(limit)}

    return app
