"""/jobs: create, list, inspect, cancel, delete, progress events, convergence downloads.

A scene posted with its files (multipart POST /jobs) enters through
service.api.routes.job_upload and joins the JSON route at admit()."""
from __future__ import annotations

import asyncio
import csv
import io
import json
import shutil
import uuid
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Response
from pydantic import TypeAdapter

from tracer import SceneError

from service.auth import quotas
from service.auth.tokens import Caller
from service.api.deps import CallerDep, Manager, SettingsDep, get_caller
from service.errors import ApiError, error_responses
from service.jobs.limits import scene_errors, scene_limits
from service.jobs.manager import FINISHED, JobConflict, JobNotFound, JobStatus
from service.api.media import CSVResponse, EventStreamResponse, JSONBytes
from service.api.pagination import PAGE_HEADERS, PageDep
from service.jobs.records import ConvergencePoint
from service.api.scene_schema import parse_request_scene
from service.api.schemas import JobCreate, JobOptions, JobSummary, JobView
from service.jobs import job_files
from service.jobs.views import job_summary, job_view

router = APIRouter(prefix="/jobs", tags=["jobs"], dependencies=[Depends(get_caller)],
                   responses=error_responses(401, 422, 429))
_summaries = TypeAdapter(list[JobSummary])
_curve = TypeAdapter(list[ConvergencePoint])
#: Coalesce bursts of tile updates into one event at most this often (seconds).
EVENT_INTERVAL_S = 0.05
#: A comment line this often keeps proxies from closing an idle event stream (seconds).
KEEP_ALIVE_S = 15.0


#: One Server-Sent Event (OpenAPI 3.1: the schema of an event stream describes each event).
_EVENT = {"type": "object", "required": ["event", "data"], "properties": {
    "event": {"type": "string", "enum": ["progress", "end"]},
    "data": {"type": "string", "contentMediaType": "application/json",
             "contentSchema": {"$ref": "#/components/schemas/JobView"}}}}


def job_for(manager, job_id: str, caller: Caller):
    """The job, if the caller may see it; another owner's job is a 404 too, so ids do not leak."""
    try:
        job = manager.get(job_id)
    except JobNotFound:
        job = None
    if job is None or not caller.may_see(job.record.owner):
        raise ApiError(404, f"path.job_id: no job {job_id!r}")
    return job


def _json(model) -> JSONBytes:
    return JSONBytes(model.model_dump_json())


def multipart_schema() -> dict:
    """The multipart body of POST /jobs (service.api.routes.job_upload takes it): the scene with
    its files, or a zip of its folder, and the JSON body's options as form fields."""
    props = {
        "scene": {"type": "string", "contentMediaType": "application/json",
                  "description": "the scene JSON (a text field or a file part), with its files "
                                 "as `files` parts; leave it out when sending `archive`"},
        "files": {"type": "array", "items": {"type": "string", "format": "binary"},
                  "description": "one part per file the scene references; each part's filename "
                                 "is the relative path the scene uses (textures/wood.png)"},
        "archive": {"type": "string", "format": "binary",
                    "description": "a zip of the scene's folder: scene.json at its root or in "
                                   "its one top-level folder, with the files it references"},
    }
    for name, prop in JobOptions.model_json_schema()["properties"].items():
        props[name] = {k: v for k, v in prop.items() if k != "title"}
    return {"type": "object", "properties": props, "additionalProperties": False}


#: The multipart body's example: a scene that brings no files (a one-sphere furnace).
MULTIPART_EXAMPLE = {"scene": json.dumps({
    "objects": [{"type": "sphere", "center": [0, 0, -3], "radius": 1,
                 "material": {"type": "diffuse", "albedo": 0.5, "emission": 1}}],
    "render": {"width": 8, "height": 8, "spp": 1}}), "name": "example"}


def admit(options: JobOptions, scene, manager, settings, caller: Caller, *,
          files: Path | None = None, warnings: tuple[str, ...] = ()):
    """Check a validated scene against the service's limits and the caller's quotas, then queue
    its job; files: the staged folder of the scene's files, kept with the job."""
    over = scene_limits(scene, settings)
    if options.tile_size is not None and options.tile_size > settings.max_tile_size:
        over.append(f"tile_size: {options.tile_size} exceeds the limit of {settings.max_tile_size}")
    if over:
        raise ApiError(422, *over)
    r = scene.render
    pixel_samples = r.width * r.height * r.spp
    job_id = scene_dir = None
    if files is not None:  # the job's own id names the folder its files are kept in; they are
        # on disk (fsynced) before the job exists, outside the admission lock
        job_id = uuid.uuid4().hex[:16]
        scene_dir = str(job_files.keep(files, manager.store.job_dir(job_id)))
    try:
        # Durable when it returns (group-committed with POSTs that arrive together); the
        # scene's compile warnings are found off the request path (service.jobs.scene_warnings).
        job = manager.create(scene, options.name, options.priority, options.tile_size,
                             options.time_limit_s, options.target_error, list(warnings),
                             owner=caller.name, adaptive=options.adaptive, job_id=job_id,
                             scene_dir=scene_dir, find_warnings=True,
                             admit=lambda: quotas.check_new_job(manager, caller, settings,
                                                                pixel_samples))
    except BaseException:
        if job_id is not None:  # over a quota: the files never became a job
            shutil.rmtree(manager.store.job_dir(job_id), ignore_errors=True)
        raise
    response = _json(job_view(job))
    response.status_code = 202
    response.headers["Location"] = f"/jobs/{job.id}"
    return response


@router.post("", status_code=202, response_model=JobView,
             openapi_extra={"requestBody": {"content": {
                 "multipart/form-data": {"schema": multipart_schema(),
                                         "example": MULTIPART_EXAMPLE}}}},
             responses={202: {"headers": {"Location": {"description": "the job's URL",
                                                       "schema": {"type": "string"}}}},
                        **error_responses(413, 422)})
def create_job(body: JobCreate, manager: Manager, settings: SettingsDep, caller: CallerDep):
    """Submit a scene. Answers at once with the queued job; watch it at Location.

    As JSON: the scene inline (files it references are refused: a JSON body brings none). As
    multipart/form-data: the scene with its files (`scene` and one `files` part per file,
    named by the path the scene uses), or `archive`, a zip of the scene's folder; the options
    are form fields. The files are kept with the job (see `files` in the answer)."""
    try:
        scene = parse_request_scene(body.scene)
    except SceneError as err:
        raise ApiError(422, *scene_errors(err)) from None
    return admit(body, scene, manager, settings, caller)


@router.get("", response_model=list[JobSummary],
            responses={200: {"headers": PAGE_HEADERS}})
async def list_jobs(manager: Manager, caller: CallerDep, page: PageDep,
                    status: Annotated[JobStatus | None, Query()] = None,
                    owner: Annotated[str | None, Query(max_length=100,
                                                       description="token name")] = None):
    """Jobs, newest first, without their convergence curves; a student sees only its own."""
    jobs = [j for j in manager.list(status) if caller.may_see(j.record.owner)
            and (owner is None or j.record.owner == owner)]
    return page.respond(jobs, lambda j: (j.record.created_at, j.id),
                        lambda page_jobs: _summaries.dump_json([job_summary(j) for j in page_jobs]))


@router.get("/{job_id}", response_model=JobView, responses=error_responses(404))
async def get_job(job_id: str, manager: Manager, caller: CallerDep):
    return _json(job_view(job_for(manager, job_id, caller)))


@router.post("/{job_id}/cancel", response_model=JobView, responses=error_responses(404, 409))
def cancel_job(job_id: str, manager: Manager, caller: CallerDep):
    """Stop a queued or running job; it keeps the image it has."""
    job_for(manager, job_id, caller)
    try:
        return _json(job_view(manager.cancel(job_id)))
    except JobConflict as err:
        raise ApiError(409, f"status: {err}") from None


@router.delete("/{job_id}", status_code=204, response_class=Response,
               responses=error_responses(404, 409))
def delete_job(job_id: str, manager: Manager, caller: CallerDep):
    """Remove a finished job and its files."""
    job_for(manager, job_id, caller)
    try:
        manager.delete(job_id)
    except (JobConflict, JobNotFound) as err:
        raise ApiError(409, f"status: {err}") from None
    return Response(status_code=204)


@router.get("/{job_id}/convergence.json", response_model=list[ConvergencePoint],
            responses=error_responses(404))
async def convergence_json(job_id: str, manager: Manager, caller: CallerDep):
    """The film's own error estimate after each pass."""
    return JSONBytes(_curve.dump_json(list(job_for(manager, job_id, caller).record.convergence)))


@router.get("/{job_id}/scene.json", response_model=dict[str, Any], responses=error_responses(404))
async def scene_json(job_id: str, manager: Manager, caller: CallerDep):
    """The job's scene, as validated (defaults filled in): what `paintfarm render` replays."""
    return JSONBytes(job_for(manager, job_id, caller).record.scene.text)


@router.get("/{job_id}/convergence.csv", response_class=CSVResponse,
            responses={200: {"content": {"text/csv": {"schema": {"type": "string"}}},
                             "description": "elapsed_s,spp,relmse,rmse: one row per pass"},
                       **error_responses(404)})
async def convergence_csv(job_id: str, manager: Manager, caller: CallerDep):
    out = io.StringIO()
    w = csv.DictWriter(out, fieldnames=["elapsed_s", "spp", "relmse", "rmse"])
    w.writeheader()
    w.writerows(p.model_dump() for p in job_for(manager, job_id, caller).record.convergence)
    return CSVResponse(out.getvalue())


@router.get("/{job_id}/events", response_class=EventStreamResponse,
            responses={200: {"content": {"text/event-stream": {"schema": _EVENT}},
                             "description": "`event: progress` with the JobView as data at "
                                            "every change, `event: end` when finished"},
                       **error_responses(404)})
async def job_events(job_id: str, manager: Manager, caller: CallerDep):
    """Server-Sent Events: a `progress` event with the job view at every change, `end` when the
    job is finished. Browsers' EventSource cannot send headers: pass ?token= instead."""
    job = job_for(manager, job_id, caller)

    async def stream():
        version = -1
        while True:
            if version != job.version:
                version = job.version
                data = job_view(job).model_dump_json()
                finished = job.status in FINISHED
                yield f"event: {'end' if finished else 'progress'}\ndata: {data}\n\n"
                if finished:
                    return
            if await manager.changed(job, version, KEEP_ALIVE_S) == version:
                yield ": keep-alive\n\n"
            await asyncio.sleep(EVENT_INTERVAL_S)

    return EventStreamResponse(stream(), headers={"Cache-Control": "no-cache"})
