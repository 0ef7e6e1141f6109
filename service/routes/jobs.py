"""/jobs: create, list, inspect, cancel, delete, progress events, convergence downloads."""
from __future__ import annotations

import asyncio
import csv
import io
from typing import Annotated

import anyio
from fastapi import APIRouter, HTTPException, Query, Response
from fastapi.responses import StreamingResponse

from tracer import SceneError, compile_scene, parse_scene

from ..deps import Manager, SettingsDep
from ..limits import scene_errors, scene_limits
from ..jobs import FINISHED, JobConflict, JobNotFound, JobStatus
from ..schemas import JobCreate, JobView
from ..views import job_view

router = APIRouter(prefix="/jobs", tags=["jobs"])


def _job(manager, job_id: str):
    try:
        return manager.get(job_id)
    except JobNotFound:
        raise HTTPException(404, [f"path.id: no job {job_id!r}"]) from None


@router.post("", status_code=202, response_model=JobView)
def create_job(body: JobCreate, manager: Manager, settings: SettingsDep, response: Response):
    try:
        scene = parse_scene(body.scene)
    except SceneError as err:
        raise HTTPException(422, scene_errors(err)) from None
    over = scene_limits(scene, settings)
    if body.tile_size is not None and body.tile_size > settings.max_tile_size:
        over.append(f"tile_size: {body.tile_size} exceeds the limit of {settings.max_tile_size}")
    if over:
        raise HTTPException(422, over)
    warnings = list(compile_scene(scene).warnings)
    job = manager.create(scene, body.name, body.priority, body.tile_size, body.time_limit_s,
                         body.target_error, warnings)
    response.headers["Location"] = f"/jobs/{job.id}"
    return job_view(job)


@router.get("", response_model=list[JobView])
def list_jobs(manager: Manager, status: Annotated[JobStatus | None, Query()] = None):
    return [job_view(j) for j in manager.list(status)]


@router.get("/{job_id}", response_model=JobView)
def get_job(job_id: str, manager: Manager):
    return job_view(_job(manager, job_id))


@router.post("/{job_id}/cancel", response_model=JobView)
def cancel_job(job_id: str, manager: Manager):
    _job(manager, job_id)
    try:
        return job_view(manager.cancel(job_id))
    except JobConflict as err:
        raise HTTPException(409, [f"status: {err}"]) from None


@router.delete("/{job_id}", status_code=204)
def delete_job(job_id: str, manager: Manager):
    _job(manager, job_id)
    try:
        manager.delete(job_id)
    except JobConflict as err:
        raise HTTPException(409, [f"status: {err}"]) from None
    return Response(status_code=204)


@router.get("/{job_id}/convergence.json")
def convergence_json(job_id: str, manager: Manager):
    return _job(manager, job_id).record["convergence"]


@router.get("/{job_id}/scene.json")
def scene_json(job_id: str, manager: Manager):
    """The job's scene, as validated (defaults filled in): what `paintfarm render` replays."""
    return _job(manager, job_id).record["scene"]


@router.get("/{job_id}/convergence.csv")
def convergence_csv(job_id: str, manager: Manager):
    out = io.StringIO()
    w = csv.DictWriter(out, fieldnames=["elapsed_s", "spp", "relmse", "rmse"])
    w.writeheader()
    w.writerows(_job(manager, job_id).record["convergence"])
    return Response(out.getvalue(), media_type="text/csv")


@router.get("/{job_id}/events")
async def job_events(job_id: str, manager: Manager):
    """Server-Sent Events: a `progress` event with the job view at every change, `end` when the
    job is finished."""
    job = _job(manager, job_id)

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
            changed = await anyio.to_thread.run_sync(manager.wait_for_change, job, version, 1.0)
            if changed == version:
                yield ": keep-alive\n\n"
            await asyncio.sleep(0.05)  # coalesce bursts of tile updates

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache"})
