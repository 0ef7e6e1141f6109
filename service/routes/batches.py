"""/batches: a course's submissions as one upload, a report per student, the files to grade from."""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Request, Response
from fastapi.responses import FileResponse
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ..batches import Batch, BatchManager, BatchNotFound, BatchOptions
from ..deps import BatchesDep, SettingsDep
from ..errors import validation_lines
from ..jobs import JobConflict
from ..report import SubmissionRow, counts
from ..submissions import BatchInputError

router = APIRouter(prefix="/batches", tags=["batches"])


class SubmissionIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    student: str = Field(min_length=1, max_length=255)
    scene: dict[str, Any]


class BatchCreate(BatchOptions):
    """POST /batches as JSON: the submissions inline, with the batch's options."""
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


def batch_summary(manager: BatchManager, batch: Batch, cls=BatchSummary) -> BatchSummary:
    rec = batch.record
    fraction, eta = manager.progress(batch)
    base = f"/batches/{rec.id}"
    fields = dict(
        id=rec.id, name=rec.name, status=rec.status, owner=rec.owner, created_at=rec.created_at,
        finished_at=rec.finished_at, counts=counts(rec.rows), progress=round(fraction, 4),
        eta_s=eta, options=manager._options_view(batch),
        links={"self": base, "report_csv": f"{base}/report.csv", "report_json": f"{base}/report.json",
               "contact_sheet": f"{base}/contact_sheet.png", "index_html": f"{base}/index.html",
               "results_zip": f"{base}/results.zip"})
    if cls is BatchView:
        fields["submissions"] = list(rec.rows)
    return cls(**fields)


def _batch(manager: BatchManager, batch_id: str) -> Batch:
    try:
        return manager.get(batch_id)
    except BatchNotFound:
        raise HTTPException(404, [f"path.id: no batch {batch_id!r}"]) from None


#: Multipart form fields that are options (all others, and a missing file, are errors).
FORM_OPTIONS = tuple(BatchOptions.model_fields)


@router.post("", status_code=202, response_model=BatchView)
async def create_batch(request: Request, manager: BatchesDep, settings: SettingsDep,
                       response: Response):
    """A multipart upload (the zip as `file`, options as form fields) or JSON
    `{"submissions": [{"student", "scene"}], ...options}`."""
    kind = request.headers.get("content-type", "")
    if kind.startswith("multipart/form-data"):
        batch = await _create_from_upload(request, manager)
    else:
        try:
            body = BatchCreate.model_validate_json(await request.body())
        except ValidationError as err:
            raise HTTPException(422, validation_lines(err.errors())) from None
        options = BatchOptions(**body.model_dump(exclude={"submissions"}))
        try:
            batch = manager.create(None, options,
                                   scenes=[(s.student, s.scene) for s in body.submissions])
        except BatchInputError as err:
            raise HTTPException(422, err.errors) from None
    response.headers["Location"] = f"/batches/{batch.id}"
    return batch_summary(manager, batch, BatchView)


async def _create_from_upload(request: Request, manager: BatchManager) -> Batch:
    form = await request.form(max_files=1, max_fields=len(FORM_OPTIONS) + 1)
    try:
        upload = form.get("file")
        unknown = [k for k in form.keys() if k != "file" and k not in FORM_OPTIONS]
        if unknown:
            raise HTTPException(422, [f"{k}: unknown field" for k in unknown])
        if upload is None or isinstance(upload, str):
            raise HTTPException(422, ["file: required: the zip of submissions, as a file field"])
        try:
            options = BatchOptions(**{k: v for k, v in form.items() if k != "file" and v != ""})
        except ValidationError as err:
            raise HTTPException(422, validation_lines(err.errors())) from None
        with tempfile.NamedTemporaryFile(suffix=".zip", delete=False) as tmp:
            shutil.copyfileobj(upload.file, tmp)
        try:
            return manager.create(Path(tmp.name), options)
        except BatchInputError as err:
            raise HTTPException(422, err.errors) from None
        finally:
            Path(tmp.name).unlink(missing_ok=True)
    finally:
        await form.close()


@router.get("", response_model=list[BatchSummary])
def list_batches(manager: BatchesDep):
    return [batch_summary(manager, b) for b in manager.list()]


@router.get("/{batch_id}", response_model=BatchView)
def get_batch(batch_id: str, manager: BatchesDep):
    return batch_summary(manager, _batch(manager, batch_id), BatchView)


@router.post("/{batch_id}/cancel", response_model=BatchView)
def cancel_batch(batch_id: str, manager: BatchesDep):
    _batch(manager, batch_id)
    try:
        return batch_summary(manager, manager.cancel(batch_id), BatchView)
    except JobConflict as err:
        raise HTTPException(409, [f"status: {err}"]) from None


@router.post("/{batch_id}/submissions/{student}/rerun", response_model=BatchView)
def rerun_submission(batch_id: str, student: str, manager: BatchesDep):
    _batch(manager, batch_id)
    try:
        return batch_summary(manager, manager.rerun(batch_id, student), BatchView)
    except KeyError:
        raise HTTPException(404, [f"path.student: no submission {student!r} in batch {batch_id!r}"]) \
            from None
    except JobConflict as err:
        raise HTTPException(409, [f"status: {err}"]) from None


_FILES = {"report.csv": "text/csv; charset=utf-8", "report.json": "application/json",
          "contact_sheet.png": "image/png", "index.html": "text/html; charset=utf-8"}


def _report_file(manager: BatchManager, batch_id: str, name: str) -> FileResponse:
    _batch(manager, batch_id)
    path = manager.report_files(batch_id) / name
    return FileResponse(path, media_type=_FILES[name], headers={"Cache-Control": "no-cache"})


@router.get("/{batch_id}/report.csv", responses={200: {"content": {"text/csv": {}}}})
def report_csv(batch_id: str, manager: BatchesDep):
    return _report_file(manager, batch_id, "report.csv")


@router.get("/{batch_id}/report.json")
def report_json(batch_id: str, manager: BatchesDep):
    return _report_file(manager, batch_id, "report.json")


@router.get("/{batch_id}/contact_sheet.png", responses={200: {"content": {"image/png": {}}}})
def contact_sheet(batch_id: str, manager: BatchesDep):
    return _report_file(manager, batch_id, "contact_sheet.png")


@router.get("/{batch_id}/index.html", responses={200: {"content": {"text/html": {}}}})
def index_html(batch_id: str, manager: BatchesDep):
    return _report_file(manager, batch_id, "index.html")


@router.get("/{batch_id}/results.zip", responses={200: {"content": {"application/zip": {}}}})
def results_zip(batch_id: str, manager: BatchesDep):
    _batch(manager, batch_id)
    path = manager.results_zip(batch_id)
    return FileResponse(path, media_type="application/zip", filename=f"batch-{batch_id}.zip")
