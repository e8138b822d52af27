"""The annotator's wire format: what the REST API takes and returns, as Pydantic models (the OpenAPI schema at
``/openapi.json`` is generated from them), and the documented error responses shared by the routes.

Inputs are strict (no string for a number, no 1 for true; ``extra="forbid"``); they state in their descriptions
the rules the server checks beyond the schema (a box must overlap the image, ...), which answer 422 with
``type: value_error``. Outputs are plain: a row is :meth:`annotator.model.Annotation.to_json`.
"""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import Header, HTTPException, Path as PathParam, Query
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, Strict, StrictBool

from annotator import interpolate
from annotator.model import MAX_TRACK_ID, Annotation
from annotator.store import ActionResult, TrackSummary
from detta_studio.types import JOINT_NAMES

MAX_INTEGER = 2**53 - 1
"""The largest frame number and version the API takes: the largest integer a JSON number carries exactly
(JavaScript's ``Number.MAX_SAFE_INTEGER``), so the schema's bounds mean what they say."""
MAX_RANGE_FRAMES = 2000
"""Most frames one ``GET /api/annotations`` may span."""


# -- field types --------------------------------------------------------------------------------------------------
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
FrameNumber = Annotated[int, Strict(), Field(ge=0, le=MAX_INTEGER, description="0-based frame index"), AS_JSON_INTEGER]
Version = Annotated[int, Strict(), Field(ge=0, le=MAX_INTEGER), AS_JSON_INTEGER]
FramePath = Annotated[int, PathParam(ge=0, le=MAX_INTEGER, description="0-based frame index")]
TrackPath = Annotated[int, PathParam(ge=0, le=MAX_TRACK_ID)]
FrameQuery = Annotated[int | None, Query(ge=0, le=MAX_INTEGER)]
Client = Annotated[str, Header(alias="X-Detta-Client", max_length=64, pattern=r"^[A-Za-z0-9_.-]*$",
                               description="who is editing (one id per browser tab): undo/redo act per client")]


# -- bodies and answers -------------------------------------------------------------------------------------------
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
    id_offset: Annotated[int, Strict(), Field(ge=0, le=MAX_TRACK_ID), AS_JSON_INTEGER] | None = Field(
        None, description="added to every prefilled track id; null = one more than the largest id in use (no "
                          "prefilled id meets a track already there); 422 when the source's largest id plus the "
                          f"offset exceeds {MAX_TRACK_ID}")


class TracksOut(BaseModel):
    tracks: list[TrackSummary]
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


# -- errors -------------------------------------------------------------------------------------------------------
def invalid(rules: str = "") -> dict:
    """The documented 422 response of an operation: schema violations, and ``rules`` it checks beyond the schema."""
    text = "a parameter or the body does not fit the schema" + (f"; or {rules}" if rules else "")
    return {422: {"model": ValidationErrorOut, "description": text}}


HOST_REFUSED = {400: {"model": DetailOut, "description": "the Host header does not name this server (name and port), "
                                                         "or the body is not UTF-8"}}
WRITE_REFUSED = {403: {"model": DetailOut, "description": "the Origin header is not this server's own origin"},
                 413: {"model": DetailOut, "description": "the body is larger than max_body_bytes of GET /api/recording"}}
NO_FRAME = {404: {"model": DetailOut, "description": "no such frame"}}


def rule_broken(loc: list[str | int], message: str) -> HTTPException:
    """The 422 of a rule beyond the schema (``loc`` names the field, as the schema's own errors do)."""
    return HTTPException(422, [{"loc": loc, "msg": message, "type": "value_error"}])


def row_out(row: Annotation) -> dict:
    return row.to_json()


def action_out(result: ActionResult) -> dict:
    return {"action": result.action, "label": result.label, "changed": len(result.rows),
            "frames": sorted({frame for frame, _ in result.rows})}
