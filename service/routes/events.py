"""GET /events: one Server-Sent Events stream for the whole job list (the web pages' live view).

A `job` event carries a job's compact view (the JobView without its growing lists) each time the
job changes; `deleted` carries {"id"} of a job that went. Nothing is replayed: a client fetches
GET /jobs when the stream opens (and on every reconnect) and applies the events after it, keeping
the newer of two views of a job by `updated_at`.
"""
from __future__ import annotations

import asyncio
import json

from fastapi import APIRouter
from fastapi.responses import StreamingResponse

from ..deps import Manager, SettingsDep
from ..views import job_view

router = APIRouter(tags=["jobs"])

#: JobView fields left out of the list-wide events: they grow with the job, and a list row does
#: not show them (the job's own stream, /jobs/{id}/events, carries everything).
HEAVY_FIELDS = {"convergence", "invalid_sample_records", "warnings", "links"}


def compact_view(job) -> dict:
    return job_view(job).model_dump(mode="json", exclude=HEAVY_FIELDS)


@router.get("/events")
async def list_events(manager: Manager, settings: SettingsDep):
    """Server-Sent Events for every job: `job` (its compact view) whenever one changes or
    appears, `deleted` when one goes. Fetch GET /jobs on open for the snapshot."""
    async def stream():
        loop = asyncio.get_running_loop()
        woken = asyncio.Event()

        def wake() -> None:  # called from whichever thread changed a job
            try:
                loop.call_soon_threadsafe(woken.set)
            except RuntimeError:  # the loop closed (service stopping): nobody is listening
                pass

        manager.add_listener(wake)
        seen = {job.id: job.version for job in manager.list()}
        try:
            # Bytes at once: EventSource reports "open" only when the first ones arrive.
            yield "retry: 1000\n: connected\n\n"
            while True:
                try:
                    await asyncio.wait_for(woken.wait(), settings.events_keepalive_s)
                except asyncio.TimeoutError:
                    yield ": keep-alive\n\n"
                    continue
                # Coalesce a burst of tile updates into one event per job.
                await asyncio.sleep(settings.events_coalesce_s)
                woken.clear()
                jobs = {job.id: job for job in manager.list()}
                for job_id, job in jobs.items():
                    if seen.get(job_id) != job.version:
                        seen[job_id] = job.version
                        yield f"event: job\ndata: {json.dumps(compact_view(job))}\n\n"
                for job_id in [i for i in seen if i not in jobs]:
                    del seen[job_id]
                    yield f"event: deleted\ndata: {json.dumps({'id': job_id})}\n\n"
        finally:
            manager.remove_listener(wake)

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache"})
