"""/batches: a course's submissions as one upload, a report per student, the files to grade from.

Batches are the staff's tool: with tokens on, a student token gets 403 on every /batches route
(whatever the id, so ids do not leak). The jobs a batch makes belong to the batch's owner.
"""
from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

from fastapi import APIRouter, Depends, Request, Response
from fastapi.responses import FileResponse
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from service.auth.tokens import Caller
from service.api.deps import BatchesDep, PageDep, get_caller
from service.course.assignment import Assignment, AssignmentError, parse_assignment
from service.course.batches import Batch, BatchManager, BatchNotFound, BatchOptions
from tracer import SceneError, parse_scene
from service.errors import ApiError, error_responses, validation_lines
from service.jobs.manager import JobConflict
from service.api.forms import read_form
from service.api.media import CSVResponse, JSONBytes, PNGResponse
from service.api.pagination import PAGE_HEADERS
from service.course.report import SubmissionRow, counts
from service.course.submissions import BatchInputError


async def staff_only(caller: Caller = Depends(get_caller)) -> Caller:
    if not caller.staff:
        raise ApiError(403, "authorization: batches are run by staff tokens")
    return caller


router = APIRouter(prefix="/batches", tags=["batches"], dependencies=[Depends(staff_only)],
                   responses=error_responses(401, 403, 422, 429))


class SubmissionIn(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    student: str = Field(min_length=1, max_length=255, description="any Unicode")
    scene: dict[str, Any] = Field(description="a scene (GET /scene.schema.json), validated per "
                                              "submission: an invalid scene is that submission's "
                                              "row with its errors, not an error of the request")


class BatchCreate(BatchOptions):
    """POST /batches as JSON: the submissions inline, with the batch's options."""
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)
    submissions: list[SubmissionIn] = Field(min_length=1)


class BatchSummary(BaseModel):
    id: str
    name: str
    status: str = Field(description="queued | running | done | canceled")
    owner: str | None
    created_at: float
    finished_at: float | None
    counts: dict[str, int]
    progress: float = Field(ge=0, le=1)
    eta_s: float | None
    options: dict[str, Any]
    links: dict[str, str]


class BatchView(BatchSummary):
    submissions: list[SubmissionRow]


_summaries = TypeAdapter(list[BatchSummary])


def batch_summary(manager: BatchManager, batch: Batch, cls=BatchSummary) -> BatchSummary:
    rec = batch.record
    fraction, eta = manager.progress(batch)
    base = f"/batches/{rec.id}"
    fields = dict(
        id=rec.id, name=rec.name, status=rec.status, owner=rec.owner, created_at=rec.created_at,
        finished_at=rec.finished_at, counts=counts(rec.rows), progress=round(fraction, 4),
        eta_s=eta, options=manager.options_view(batch),
        links={"self": base, "report_csv": f"{base}/report.csv", "report_json": f"{base}/report.json",
               "contact_sheet": f"{base}/contact_sheet.png", "index_html": f"{base}/index.html",
               "results_zip": f"{base}/results.zip"})
    if cls is BatchView:
        fields["submissions"] = list(rec.rows)
    return cls(**fields)


def _view(manager: BatchManager, batch: Batch, status: int = 200) -> JSONBytes:
    return JSONBytes(batch_summary(manager, batch, BatchView).model_dump_json(), status_code=status)


def _batch(manager: BatchManager, batch_id: str) -> Batch:
    try:
        return manager.get(batch_id)
    except BatchNotFound:
        raise ApiError(404, f"path.batch_id: no batch {batch_id!r}") from None


#: Multipart form fields that are options (all others, and a missing file, are errors).
FORM_OPTIONS = tuple(BatchOptions.model_fields)


def _upload_schema() -> dict:
    props = {"file": {"type": "string", "format": "binary",
                      "description": "a .zip: <student>.json files or <student>/ folders"}}
    for name, prop in BatchOptions.model_json_schema()["properties"].items():
        props[name] = prop
    props["assignment"] = {"type": "string", "description": "the assignment as JSON text "
                           "(docs/assignment.schema.json)"}
    return {"type": "object", "required": ["file"], "properties": props,
            "additionalProperties": False}


def openapi_components() -> dict:
    schema = BatchCreate.model_json_schema(ref_template="#/components/schemas/{model}")
    defs = schema.pop("$defs", {})
    return {"BatchCreate": schema, **defs}


@router.post("", status_code=202, response_model=BatchView,
             openapi_extra={"requestBody": {"required": True, "content": {
                 "application/json": {"schema": {"$ref": "#/components/schemas/BatchCreate"}},
                 "multipart/form-data": {"schema": _upload_schema()}}}},
             responses={202: {"headers": {"Location": {"description": "the batch's URL",
                                                       "schema": {"type": "string"}}}},
                        **error_responses(413, 422)})
async def create_batch(request: Request, manager: BatchesDep, caller: Caller = Depends(staff_only)):
    """A multipart upload (the zip as `file`, options as form fields) or JSON
    `{"submissions": [{"student", "scene"}], ...options}`. Every submission is validated on its
    own: a broken one is a row with its errors, never a failed request."""
    if request.headers.get("content-type", "").startswith("multipart/form-data"):
        batch = await _create_from_upload(request, manager, caller)
    else:
        raw = await request.body()
        assignment = None
        try:
            data = json.loads(raw)
        except ValueError:
            data = None
        if isinstance(data, dict) and "assignment" in data:
            assignment = _assignment(data.pop("assignment"))
            raw = json.dumps(data)
        try:
            body = BatchCreate.model_validate_json(raw)
        except ValidationError as err:
            raise ApiError(422, *validation_lines(err.errors())) from None
        options = BatchOptions(**body.model_dump(exclude={"submissions", "assignment"}))
        options, reference_scene = _with_assignment(options, assignment)
        try:
            batch = manager.create(None, options, owner=caller.name,
                                   scenes=[(s.student, s.scene) for s in body.submissions],
                                   reference_scene=reference_scene)
        except BatchInputError as err:
            raise ApiError(422, *err.errors) from None
    response = _view(manager, batch, 202)
    response.headers["Location"] = f"/batches/{batch.id}"
    return response


def _assignment(value) -> Assignment | None:
    """The assignment of a request (an object, or JSON text in a form field), errors named
    assignment.<path>."""
    if value is None or value == "":
        return None
    try:
        return parse_assignment(value if isinstance(value, (dict, str, bytes)) else
                                json.dumps(value))
    except AssignmentError as err:
        raise ApiError(422, *[f"assignment.{e}" if not e.startswith("(") else
                              f"assignment: {e.split(': ', 1)[-1]}" for e in err.errors]) from None


def _with_assignment(options: BatchOptions, assignment: Assignment | None):
    """(options with the assignment's budget in force, the reference scene to render or None)."""
    if assignment is None:
        return options, None
    ref = assignment.reference
    reference_scene = None
    if ref is not None and ref.file is not None:
        raise ApiError(422, "assignment.reference.file: an image file is for the CLI; over HTTP "
                            "render the reference as a job and give reference.job")
    if ref is not None and ref.scene is not None:
        if not isinstance(ref.scene, dict):
            raise ApiError(422, "assignment.reference.scene: over HTTP give the scene inline "
                                "(an object), not a path")
        try:
            reference_scene = parse_scene(ref.scene)
        except SceneError as err:
            raise ApiError(422, *[f"assignment.reference.scene.{e}" for e in err.errors]) from None
    return options.with_assignment(assignment), reference_scene


#: The largest form field of an upload but the zip (Starlette's default): the options and the
#: assignment's JSON; the submissions go in the zip.
FORM_FIELD_MAX_BYTES = 1 << 20


async def _read_form(request: Request):
    return await read_form(
        request, max_files=1, max_fields=len(FORM_OPTIONS) + 1,
        max_part_size=FORM_FIELD_MAX_BYTES,
        too_many_files="file: one file field only, the zip of submissions",
        too_many_fields="body: too many form fields (expected file, assignment and the options "
                        f"{', '.join(FORM_OPTIONS)})",
        too_large=f"body: a form field is larger than {FORM_FIELD_MAX_BYTES} bytes (the "
                  "submissions go in the zip)")


async def _create_from_upload(request: Request, manager: BatchManager, caller: Caller) -> Batch:
    form = await _read_form(request)
    try:
        unknown = [k for k in form.keys() if k != "file" and k not in FORM_OPTIONS]
        if unknown:
            raise ApiError(422, *[f"{k}: unknown field" for k in unknown])
        upload = form.get("file")
        if upload is None or isinstance(upload, str):
            raise ApiError(422, "file: required: the zip of submissions, as a file field")
        assignment = _assignment(form.get("assignment"))
        try:
            options = BatchOptions(**{k: v for k, v in form.items()
                                      if k not in ("file", "assignment") and v != ""})
        except ValidationError as err:
            raise ApiError(422, *validation_lines(err.errors())) from None
        options, reference_scene = _with_assignment(options, assignment)
        with tempfile.NamedTemporaryFile(suffix=".zip", delete=False) as tmp:
            shutil.copyfileobj(upload.file, tmp)
        try:
            return manager.create(Path(tmp.name), options, owner=caller.name,
                                  reference_scene=reference_scene)
        except BatchInputError as err:
            raise ApiError(422, *err.errors) from None
        finally:
            Path(tmp.name).unlink(missing_ok=True)
    finally:
        await form.close()


@router.get("", response_model=list[BatchSummary], responses={200: {"headers": PAGE_HEADERS}})
def list_batches(manager: BatchesDep, page: PageDep):
    """Batches, newest first, without their rows."""
    return page.respond(manager.list(), lambda b: (b.record.created_at, b.id),
                        lambda batches: _summaries.dump_json([batch_summary(manager, b) for b in batches]))


@router.get("/{batch_id}", response_model=BatchView, responses=error_responses(404))
def get_batch(batch_id: str, manager: BatchesDep):
    return _view(manager, _batch(manager, batch_id))


@router.post("/{batch_id}/cancel", response_model=BatchView, responses=error_responses(404, 409))
def cancel_batch(batch_id: str, manager: BatchesDep):
    """Cancel the batch's unfinished submissions; their partial images are kept."""
    _batch(manager, batch_id)
    try:
        return _view(manager, manager.cancel(batch_id))
    except JobConflict as err:
        raise ApiError(409, f"status: {err}") from None


@router.post("/{batch_id}/submissions/{student}/rerun", response_model=BatchView,
             responses=error_responses(404, 409))
def rerun_submission(batch_id: str, student: str, manager: BatchesDep):
    """Render one submission again, validated again from its stored files: the same bits."""
    _batch(manager, batch_id)
    try:
        return _view(manager, manager.rerun(batch_id, student))
    except KeyError:
        raise ApiError(404, f"path.student: no submission {student!r} in batch {batch_id!r}") \
            from None
    except JobConflict as err:
        raise ApiError(409, f"status: {err}") from None


class RegradeIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    assignment: dict[str, Any] = Field(description="the new assignment (docs/assignment.schema.json)")


class MovedScore(BaseModel):
    student: str
    old_score: float | None
    new_score: float | None
    change: float


class RegradeOut(BaseModel):
    batch: BatchView
    moved: list[MovedScore]


@router.post("/{batch_id}/regrade", response_model=RegradeOut, responses=error_responses(404, 409))
def regrade_batch(batch_id: str, body: RegradeIn, manager: BatchesDep):
    """Score a finished batch again under a new assignment (tests, points, thresholds) without
    rendering; the answer lists whose score moved and by how much (also moved.csv)."""
    _batch(manager, batch_id)
    assignment = _assignment(body.assignment)
    try:
        moved = manager.regrade(batch_id, assignment)
    except JobConflict as err:
        raise ApiError(409, f"status: {err}") from None
    view = batch_summary(manager, manager.get(batch_id), BatchView)
    return JSONBytes(RegradeOut(batch=view, moved=[MovedScore(
        student=m.student, old_score=m.old, new_score=m.new, change=m.change)
        for m in moved]).model_dump_json())


class HTMLResponse(Response):
    media_type = "text/html"


def _file(manager: BatchManager, batch_id: str, name: str, cls: type[Response]) -> Response:
    _batch(manager, batch_id)
    return cls(manager.report_file(batch_id, name), headers={"Cache-Control": "no-cache"})


def _declared(media: str, what: str) -> dict:
    return {200: {"content": {media: {"schema": {"type": "string"}}}, "description": what},
            **error_responses(404)}


@router.get("/{batch_id}/report.csv", response_class=CSVResponse,
            responses=_declared("text/csv", "one row per submission"))
def report_csv(batch_id: str, manager: BatchesDep):
    return _file(manager, batch_id, "report.csv", CSVResponse)


@router.get("/{batch_id}/report.json", responses=error_responses(404))
def report_json(batch_id: str, manager: BatchesDep) -> dict[str, Any]:
    """The rows, the options and the counts per status."""
    return _file(manager, batch_id, "report.json", JSONBytes)


@router.get("/{batch_id}/contact_sheet.png", response_class=PNGResponse,
            responses=_declared("image/png", "a labelled thumbnail per submission"))
def contact_sheet(batch_id: str, manager: BatchesDep):
    return _file(manager, batch_id, "contact_sheet.png", PNGResponse)


@router.get("/{batch_id}/index.html", response_class=HTMLResponse,
            responses=_declared("text/html", "the report as one offline page"))
def index_html(batch_id: str, manager: BatchesDep):
    return _file(manager, batch_id, "index.html", HTMLResponse)


@router.get("/{batch_id}/results.zip", response_class=FileResponse,
            responses=_declared("application/zip", "every output file of the batch"))
def results_zip(batch_id: str, manager: BatchesDep):
    _batch(manager, batch_id)
    return FileResponse(manager.results_zip(batch_id), media_type="application/zip",
                        filename=f"batch-{batch_id}.zip")
