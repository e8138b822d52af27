"""The studio's server: the page of ``web/studio/`` and a JSON API over one folder of recordings.

:func:`create_app` builds an independent app (no global state). The API:

* ``GET /api/recordings`` — every recording of the folder (rescanned each time: new files appear) with frames,
  duration, size, channels, annotation progress and its results files; ``GET /api/recordings/{name}/thumbnail``.
* ``GET /api/choices`` — the detectors, trackers, modules and filters a run may use, and the default detector per
  recording (public detections → replay, depth + calibration + ground plane → depth, else hog).
* ``POST /api/runs`` ``{"recording", "options": {...}}`` — queue a pipeline run; ``GET /api/runs`` ·
  ``GET /api/runs/{id}`` · ``GET /api/runs/{id}/events`` (server-sent events, one per progress change, until the run
  ends) · ``POST /api/runs/{id}/cancel``.
* ``GET /api/results/{name}/summary`` — a run's figures (:func:`detta_studio.report.summary.run_summary`);
  ``GET /results/{name}/report.html`` — its self-contained report page.
* ``POST /api/open`` ``{"tool": "annotate" | "rerun" | "view", "recording", "results"}`` → ``{"url"}`` of the tool
  started on free loopback ports.

Names in requests are file names the last folder scan listed, never paths. The ``Host`` header must be a loopback
name and writes from another origin are refused, as in the annotation tool.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from fastapi import FastAPI, HTTPException
from fastapi.responses import HTMLResponse, JSONResponse, Response, StreamingResponse
from pydantic import BaseModel, ConfigDict, Field

from annotator.app import LOOPBACK_HOSTS, WEB_DIR, _LocalOnly, _web_files
from detta_studio.errors import DettaError
from detta_studio.studio.catalog import Catalog, thumbnail_jpeg
from detta_studio.studio.jobs import RunOptions, RunQueue
from detta_studio.studio.viewers import TOOLS, ToolLauncher

STUDIO_WEB_DIR = WEB_DIR / "studio"
EVENT_INTERVAL_S = 0.25
"""How often the event stream of a run looks for progress."""


@dataclass(frozen=True)
class StudioConfig:
    """What one studio serves: ``folder`` of recordings; ``allowed_hosts`` as in the annotation tool."""

    folder: Path
    allowed_hosts: tuple[str, ...] | None = LOOPBACK_HOSTS
    web_dir: Path = STUDIO_WEB_DIR


class RunOptionsBody(BaseModel):
    """:class:`RunOptions` on the wire, with its defaults."""

    model_config = ConfigDict(extra="forbid")
    detector: str = Field(RunOptions.detector, max_length=100)
    tracker: str = Field(RunOptions.tracker, max_length=100)
    head: str = Field(RunOptions.head, max_length=100)
    skeleton: str = Field(RunOptions.skeleton, max_length=100)
    stride: int = Field(RunOptions.stride, ge=1, le=100)
    filter: str = Field(RunOptions.filter, max_length=100)
    max_frames: int = Field(RunOptions.max_frames, ge=0, description="0 = every frame")


class RunRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    recording: str = Field(max_length=500)
    options: RunOptionsBody = Field(default_factory=RunOptionsBody)


class OpenRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    tool: Literal["annotate", "rerun", "view"]
    recording: str | None = Field(None, max_length=500)
    results: str | None = Field(None, max_length=500)


def _default_detector(channels: dict[str, bool]) -> str:
    """The detector ``detta run`` would choose for a catalog entry's channels."""
    from detta_studio.pipeline_options import detector_for_channels

    return detector_for_channels(public_detections=bool(channels.get("public_detections")), depth=bool(channels.get("depth")),
                                 calibration=bool(channels.get("calibration")), ground_plane=bool(channels.get("ground_plane")))


class StudioState:
    """The catalog, the run queue, the tools and the summaries computed so far (by results name and mtime)."""

    def __init__(self, folder: Path) -> None:
        self.catalog = Catalog(folder)
        self.runs = RunQueue()
        self.tools = ToolLauncher()
        self._summaries: dict[str, tuple[int, dict]] = {}
        self._lock = threading.Lock()

    def summary(self, name: str) -> dict:
        from detta_studio.report.summary import run_summary

        path = self.catalog.results_path(name)
        mtime = path.stat().st_mtime_ns
        with self._lock:
            cached = self._summaries.get(name)
            if cached is None or cached[0] != mtime:
                cached = (mtime, run_summary(path))
                self._summaries[name] = cached
            return cached[1]

    def close(self) -> None:
        self.runs.close()
        self.tools.close()


def _not_found(error: DettaError) -> HTTPException:
    return HTTPException(404, str(error))


def create_app(config: StudioConfig) -> FastAPI:
    """The studio app of ``config``. Its shutdown (the server's lifespan) cancels the runs and ends every tool it
    started; without a lifespan (a test client used without ``with``) call ``app.state.studio.close()``."""
    state = StudioState(Path(config.folder))
    web = _web_files(Path(config.web_dir))

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        # here, not after server.run(): uvicorn re-raises SIGTERM once it has shut down, which ends the process
        yield
        state.close()

    app = FastAPI(title="DetTA Studio", version="1", docs_url=None, redoc_url=None, lifespan=lifespan)
    app.state.studio = state
    app.add_middleware(_LocalOnly, allowed_hosts=config.allowed_hosts)

    @app.get("/", include_in_schema=False)
    def index() -> Response:
        body, media = web["index.html"]
        return Response(body, media_type=media, headers={"Cache-Control": "no-cache"})

    @app.get("/static/{name:path}", include_in_schema=False)
    def static(name: str) -> Response:
        if name not in web:
            raise HTTPException(404, f"{name}: no such file")
        body, media = web[name]
        return Response(body, media_type=media, headers={"Cache-Control": "no-cache"})

    @app.get("/api/recordings")
    def recordings() -> dict:
        listing = state.catalog.scan()
        return {"folder": str(state.catalog.folder), "recordings": listing}

    @app.get("/api/recordings/{name}/thumbnail")
    def thumbnail(name: str) -> Response:
        try:
            return Response(thumbnail_jpeg(state.catalog.recording_path(name)), media_type="image/jpeg",
                            headers={"Cache-Control": "max-age=60"})
        except DettaError as error:
            raise _not_found(error) from None

    @app.get("/api/choices")
    def choices() -> dict:
        from detta_studio.analyze import DEFAULT_SKELETON_MODULE, HEAD_MODULES, SKELETON_MODULES
        from detta_studio.detect import DETECTORS
        from detta_studio.filters.attributes import FILTERS
        from detta_studio.pipeline import GROUND_TRUTH_TRACKER, NO_MODULE
        from detta_studio.track import TRACKERS

        return {"detector": list(DETECTORS), "tracker": [*TRACKERS, GROUND_TRUTH_TRACKER],
                "head": [*HEAD_MODULES, NO_MODULE], "skeleton": [*SKELETON_MODULES, NO_MODULE], "filter": list(FILTERS),
                "default_skeleton": DEFAULT_SKELETON_MODULE,
                "default_detector": {r["name"]: _default_detector(r["channels"]) for r in state.catalog.scan()}}

    @app.post("/api/runs", status_code=201)
    def submit(request: RunRequest) -> dict:
        try:
            path = state.catalog.recording_path(request.recording)
        except DettaError as error:
            raise _not_found(error) from None
        try:
            run = state.runs.submit(path, RunOptions(**request.options.model_dump()))
        except DettaError as error:
            raise HTTPException(422, str(error)) from None
        return run.to_json()

    @app.get("/api/runs")
    def runs() -> dict:
        return {"runs": [run.to_json() for run in state.runs.all()]}

    def _run(run_id: int):
        try:
            return state.runs.get(run_id)
        except DettaError as error:
            raise _not_found(error) from None

    @app.get("/api/runs/{run_id}")
    def run(run_id: int) -> dict:
        return _run(run_id).to_json()

    @app.post("/api/runs/{run_id}/cancel")
    def cancel(run_id: int) -> dict:
        _run(run_id)
        return state.runs.cancel(run_id).to_json()

    @app.get("/api/runs/{run_id}/events")
    async def events(run_id: int) -> StreamingResponse:
        watched = _run(run_id)

        async def stream():
            last = None
            while True:
                current = watched.to_json()
                key = (current["state"], current["frames_done"], current["error"])
                if key != last:
                    last = key
                    yield f"data: {json.dumps(current)}\n\n"
                if current["state"] in ("done", "failed", "cancelled"):
                    return
                await asyncio.sleep(EVENT_INTERVAL_S)

        return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})

    @app.get("/api/results/{name}/summary")
    def summary(name: str) -> JSONResponse:
        try:
            return JSONResponse(state.summary(name))
        except DettaError as error:
            raise _not_found(error) from None

    @app.get("/results/{name}/report.html", include_in_schema=False)
    def report(name: str) -> HTMLResponse:
        from detta_studio.report.html import render_report

        try:
            return HTMLResponse(render_report(state.catalog.results_path(name)))
        except DettaError as error:
            raise _not_found(error) from None

    @app.post("/api/open")
    def open_tool(request: OpenRequest) -> dict:
        try:
            results = state.catalog.results_path(request.results) if request.results else None
            recording_name = request.recording or (state.catalog.results_of(request.results) if request.results else None)
            if recording_name is None:
                raise DettaError("name a recording or a results file")
            recording = state.catalog.recording_path(recording_name)
        except DettaError as error:
            raise _not_found(error) from None
        try:
            process = state.tools.open(request.tool, recording, results)
        except DettaError as error:
            raise HTTPException(503, str(error)) from None
        return {"tool": request.tool, "url": process.url}

    @app.get("/api/tools")
    def tools() -> dict:
        return {"tools": list(TOOLS), "running": state.tools.running()}

    return app
