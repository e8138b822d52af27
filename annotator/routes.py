"""The annotation server's routes, as FastAPI routers over one :class:`Served` recording (``app.state.served``).

The contract (OpenAPI at ``/openapi.json``, browsable at ``/docs``; bodies and answers in :mod:`annotator.wire`):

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

Routers: :data:`ui` (``/`` and ``/static/...``, the files of ``web/``), :data:`docs` (``/docs``: Swagger UI from
the files of the ``swagger-ui-bundle-v2`` package, no CDN), :data:`frames` (the recording, images and rows),
:data:`tracks` (track operations) and :data:`actions` (prefill, undo, redo, the log).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Depends, HTTPException, Query, Request
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import JSONResponse, Response

from annotator import interpolate, prefill
from annotator.images import FrameImages
from annotator.model import MAX_TRACK_ID, Annotation, check, normalise
from annotator.store import AnnotationStore, TrackConflict, VersionConflict
from annotator.wire import (
    MAX_INTEGER, MAX_RANGE_FRAMES, NO_FRAME, WRITE_REFUSED, ActionConflictOut, ActionOut, ActionsOut, AnnotationIn, AnnotationOut,
    AnnotationsOut, Client, DeletedOut, DetailOut, FramePath, FrameQuery, InterpolateIn, PrefillIn, PrefillOut,
    RecordingOut, RelabelIn, RowConflictOut, TrackConflictOut, TrackPath, TracksOut, action_out, invalid, row_out,
    rule_broken,
)
from detta_studio.recording.reader import Recording
from detta_studio.types import JOINT_NAMES, SKELETON_EDGES

DESCRIPTION = ("A REST API over one recording and its annotation store: every edit is saved when the call returns; "
               "a write names the row version it last saw (409 when another client changed it first). The browser "
               "UI is at /.")
"""What the OpenAPI schema says the API is."""


@dataclass(frozen=True)
class Served:
    """What one app serves: the open recording and store, its frame images, the UI files and Swagger UI's (relative
    path → bytes, media type), the recording's ``fingerprint`` (a cache key for images), frame times (s from the first frame,
    shape (frames,)), the prefill sources available and the results MCAP to prefill from (None = none)."""

    recording: Recording
    store: AnnotationStore
    images: FrameImages
    web: dict[str, tuple[bytes, str]]
    docs: dict[str, tuple[bytes, str]]
    fingerprint: str
    times_s: np.ndarray
    sources: tuple[str, ...]
    results_path: Path | None
    max_body_bytes: int

    @property
    def frames(self) -> int:
        return self.recording.info.frame_count

    def frame_index(self, frame: int) -> int:
        """``frame`` if the recording has it; 404 otherwise."""
        if not 0 <= frame < self.frames:
            raise HTTPException(404, f"frame {frame} out of range (0..{self.frames - 1})")
        return frame

    def last_frame(self, last: int | None) -> int:
        """An inclusive range's end: ``last``, or the last frame for None."""
        return self.frames - 1 if last is None else last

    def close(self) -> None:
        self.store.close()
        self.recording.close()


def _served(request: Request) -> Served:
    return request.app.state.served


Serving = Annotated[Served, Depends(_served)]


def _row_conflict(error: VersionConflict) -> JSONResponse:
    current = next(iter(error.rows.values()))
    return JSONResponse({"detail": str(error), "current": None if current is None else row_out(current)}, 409)


def _action_conflict(error: VersionConflict) -> JSONResponse:
    rows = [row_out(r) for r in error.rows.values() if r is not None]
    return JSONResponse({"detail": str(error), "rows": rows, "frames": sorted({f for f, _ in error.rows})}, 409)


# -- the UI ---------------------------------------------------------------------------------------------------------
ui = APIRouter(include_in_schema=False)


def _file(files: dict[str, tuple[bytes, str]], name: str) -> Response:
    if name not in files:
        raise HTTPException(404, "no such file")
    data, media = files[name]
    return Response(data, media_type=media, headers={"Cache-Control": "no-cache"})


@ui.get("/")
def index(served: Serving) -> Response:
    return _file(served.web, "index.html")


@ui.get("/static/{name:path}")
def static(served: Serving, name: str) -> Response:
    return _file(served.web, name)


# -- the API's docs -------------------------------------------------------------------------------------------------
docs = APIRouter(prefix="/docs", include_in_schema=False)
SWAGGER_FILES = ("swagger-ui-bundle.js", "swagger-ui.css", "favicon-32x32.png")
"""The files of Swagger UI that ``/docs`` loads (from ``swagger_ui_bundle.swagger_ui_path``)."""


@docs.get("")
def swagger_ui() -> Response:
    return get_swagger_ui_html(
        openapi_url="/openapi.json", title="DetTA annotator API", swagger_js_url="/docs/swagger-ui-bundle.js",
        swagger_css_url="/docs/swagger-ui.css", swagger_favicon_url="/docs/favicon-32x32.png",
        swagger_ui_parameters={"validatorUrl": None},  # no badge fetched from validator.swagger.io
    )


@docs.get("/{name}")
def swagger_file(served: Serving, name: str) -> Response:
    return _file(served.docs, name)


# -- the recording, its images and rows -----------------------------------------------------------------------------
frames = APIRouter(prefix="/api")


@frames.get("/recording", response_model=RecordingOut)
def get_recording(served: Serving) -> dict:
    info = served.recording.info
    return {
        "name": served.recording.path.name, "fingerprint": served.fingerprint, "frames": served.frames,
        "width": info.width, "height": info.height, "fps": info.fps, "duration_s": info.duration_s,
        "joint_names": list(JOINT_NAMES), "skeleton_edges": [list(e) for e in SKELETON_EDGES],
        "annotated": served.store.counts(), "prefill_sources": list(served.sources),
        "interpolation_methods": list(interpolate.INTERPOLATORS), "max_body_bytes": served.max_body_bytes,
    }


@frames.get("/frames/{frame}/image", response_class=Response,
            responses={200: {"content": {"image/jpeg": {}, "image/png": {}}}, **NO_FRAME, **invalid()})
def get_image(served: Serving, frame: FramePath,
              rec: Annotated[str | None, Query(max_length=64, description="the recording's fingerprint")] = None) -> Response:
    data, media = served.images.get(served.frame_index(frame))
    cache = "private, max-age=31536000, immutable" if rec == served.fingerprint else "no-cache"
    return Response(data, media_type=media, headers={"Cache-Control": cache, "ETag": f'"{served.fingerprint}-{frame}"'})


@frames.get("/frames/{frame}/annotations", response_model=AnnotationsOut, responses={**NO_FRAME, **invalid()})
def get_frame(served: Serving, frame: FramePath) -> dict:
    return {"annotations": [row_out(r) for r in served.store.frame(served.frame_index(frame))]}


@frames.get("/annotations", response_model=AnnotationsOut,
            responses=invalid(f"last is before first or more than {MAX_RANGE_FRAMES} frames after it"))
def get_range(served: Serving, first: FrameQuery = 0,
              last: Annotated[int | None, Query(ge=0, le=MAX_INTEGER, description=f"default: first + {MAX_RANGE_FRAMES - 1}")] = None) -> dict:
    first = first or 0
    last = first + MAX_RANGE_FRAMES - 1 if last is None else last
    if last < first or last - first >= MAX_RANGE_FRAMES:
        raise rule_broken(["query", "last"], f"last must be in first..first+{MAX_RANGE_FRAMES - 1}")
    return {"annotations": [row_out(r) for r in served.store.frames(first, last)]}


@frames.put("/frames/{frame}/annotations/{track_id}", response_model=AnnotationOut,
            responses={**NO_FRAME, 409: {"model": RowConflictOut}, **WRITE_REFUSED,
                       **invalid("the box or a joint breaks a rule of the body's description (outside the image)")})
def put_row(served: Serving, frame: FramePath, track_id: TrackPath, body: AnnotationIn, client: Client = "") -> dict | JSONResponse:
    served.frame_index(frame)
    row = Annotation(frame=frame, track_id=track_id, box=body.box, head_yaw_deg=body.head_yaw_deg,
                     joints=None if body.joints is None else tuple(tuple(j) for j in body.joints),
                     ignore=body.ignore, keyframe=body.keyframe, source="manual")
    info = served.recording.info
    problems = check(row, info.width, info.height, served.frames)
    if problems:
        raise HTTPException(422, [{"loc": ["body", *p.loc], "msg": p.message, "type": "value_error"} for p in problems])
    try:
        return row_out(served.store.put(normalise(row), body.version, client))
    except VersionConflict as error:
        return _row_conflict(error)


@frames.delete("/frames/{frame}/annotations/{track_id}", response_model=DeletedOut,
               responses={**NO_FRAME, 409: {"model": RowConflictOut}, **WRITE_REFUSED, **invalid()})
def delete_row(served: Serving, frame: FramePath, track_id: TrackPath, version: Annotated[int, Query(ge=0, le=MAX_INTEGER)],
               client: Client = "") -> dict | JSONResponse:
    served.frame_index(frame)
    try:
        return {"deleted": row_out(served.store.delete(frame, track_id, version, client))}
    except VersionConflict as error:
        return _row_conflict(error)


# -- tracks ---------------------------------------------------------------------------------------------------------
tracks = APIRouter(prefix="/api/tracks")


@tracks.get("", response_model=TracksOut)
def get_tracks(served: Serving) -> dict:
    return {"tracks": served.store.tracks(), "next_track_id": served.store.counts()["next_track_id"]}


@tracks.get("/{track_id}/annotations", response_model=AnnotationsOut, responses=invalid())
def get_track(served: Serving, track_id: TrackPath) -> dict:
    return {"annotations": [row_out(r) for r in served.store.track(track_id)]}


@tracks.post("/{track_id}/relabel", response_model=ActionOut,
             responses={409: {"model": TrackConflictOut}, **WRITE_REFUSED, **invalid("to_track_id is the track's own id")})
def relabel(served: Serving, track_id: TrackPath, body: RelabelIn, client: Client = "") -> dict | JSONResponse:
    if body.to_track_id == track_id:
        raise rule_broken(["body", "to_track_id"], "is the track's own id")
    try:
        return action_out(served.store.relabel(track_id, body.to_track_id, body.first, served.last_frame(body.last), client))
    except TrackConflict as error:
        return JSONResponse({"detail": str(error), "frames": error.frames}, 409)


@tracks.post("/{track_id}/interpolate", response_model=ActionOut, responses={**WRITE_REFUSED, **invalid()})
def interpolate_track(served: Serving, track_id: TrackPath, body: InterpolateIn, client: Client = "") -> dict:
    filled = interpolate.fill(served.store.track(track_id), body.method, served.times_s, body.first, served.last_frame(body.last))
    label = f"{body.method} interpolation of track {track_id}"
    return action_out(served.store.replace_rows(filled, keep_keyframes=True, client=client, label=label))


@tracks.delete("/{track_id}", response_model=ActionOut, responses={**WRITE_REFUSED, **invalid()})
def delete_track(served: Serving, track_id: TrackPath, first: FrameQuery = 0, last: FrameQuery = None, client: Client = "") -> dict:
    return action_out(served.store.delete_track(track_id, first or 0, served.last_frame(last), client))


# -- prefill, undo, redo, the log -----------------------------------------------------------------------------------
actions = APIRouter(prefix="/api")


@actions.post("/prefill", response_model=PrefillOut, responses={
    404: {"model": DetailOut, "description": "no such source"}, **WRITE_REFUSED,
    **invalid(f"the source's largest track id plus id_offset exceeds {MAX_TRACK_ID}, or the source's rows do not "
              "fit the recording")})
def prefill_rows(served: Serving, body: PrefillIn, client: Client = "") -> dict:
    if body.source not in served.sources:
        raise HTTPException(404, f"no {body.source!r} source for this recording "
                                 f"(available: {', '.join(served.sources) or 'none'})")
    with Recording(served.recording.path) as own:
        if body.source == "gt":
            rows = prefill.ground_truth_rows(own)
        else:
            with Recording(served.results_path) as results:
                rows = prefill.result_rows(results, own)
    offset = served.store.counts()["next_track_id"] if body.id_offset is None else body.id_offset
    if rows and max(r.track_id for r in rows) + offset > MAX_TRACK_ID:
        raise rule_broken(["body", "id_offset"], f"track ids would exceed {MAX_TRACK_ID}")
    shifted = [replace(r, track_id=r.track_id + offset) for r in rows]
    result = served.store.add(shifted, client, f"prefill from {body.source} ({len(rows)} rows, ids +{offset})")
    return {**action_out(result), "skipped": len(rows) - len(result.rows)}


@actions.post("/undo", response_model=ActionOut, responses={409: {"model": ActionConflictOut}, **WRITE_REFUSED, **invalid()})
def undo(served: Serving, client: Client = "") -> dict | JSONResponse:
    try:
        return action_out(served.store.undo(client))
    except VersionConflict as error:
        return _action_conflict(error)


@actions.post("/redo", response_model=ActionOut, responses={409: {"model": ActionConflictOut}, **WRITE_REFUSED, **invalid()})
def redo(served: Serving, client: Client = "") -> dict | JSONResponse:
    try:
        return action_out(served.store.redo(client))
    except VersionConflict as error:
        return _action_conflict(error)


@actions.get("/actions", response_model=ActionsOut, responses=invalid())
def get_actions(served: Serving, limit: Annotated[int, Query(ge=1, le=1000)] = 50) -> dict:
    return {"actions": served.store.actions(limit)}


ROUTERS = (ui, docs, frames, tracks, actions)
