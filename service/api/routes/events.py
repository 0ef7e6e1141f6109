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

from service.api.deps import CallerDep, Manager, SettingsDep
from service.errors import error_responses
from service.api.media import EventStreamResponse
from service.jobs.views import job_view

router = APIRouter(tags=["jobs"])
#: One event of the stream (OpenAPI 3.1: the schema of an event stream describes each event).
_EVENT = {"type": "object", "required": ["event", "data"], "properties": {
    "event": {"type": "string", "enum": ["job", "deleted"]},
    "data": {"type": "string", "contentMediaType": "application/json"}}}

#: JobView fields left out of the list-wide events: they grow with the job, and a list row does
#: not show them (the job's own stream, /jobs/{id}/events, carries everything).
HEAVY_FIELDS = {"convergence", "invalid_sample_records", "warnings", "links"}


def compact_view(job) -> dict:
    return job_view(job).model_dump(mode="json", exclude=HEAVY_FIELDS)


@router.get("/events", response_class=EventStreamResponse,
            responses={200: {"content": {"text/event-stream": {"schema": _EVENT}},
                             "description": "`event: job` with a job's compact view whenever it "
                                            "changes, `event: deleted` with {\"id\"}"},
                       **error_responses(401, 429)})
async def list_events(manager: Manager, settings: SettingsDep, caller: CallerDep):
    """Server-Sent Events for every job the caller may see: `job` (its compact view) whenever
    one changes or appears, `deleted` when one goes. Fetch GET /jobs on open for the snapshot.
    Browsers' EventSource cannot send headers: pass ?token= (or the cookie) instead."""
    def visible():
        return [job for job in manager.list() if caller.may_see(job.record.owner)]

    async def stream():
        loop = asyncio.get_running_loop()
        woken = asyncio.Event()

        def wake() -> None:  # called from whichever thread changed a job
            try:
                loop.call_soon_threadsafe(woken.set)
            except RuntimeError:  # the loop closed (service stopping): nobody is listening
                pass

        manager.add_listener(wake)
        seen = {job.id: job.version for job in visible()}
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
                jobs = {job.id: job for job in visible()}
                for job_id, job in jobs.items():
                    if seen.get(job_id) != job.version:
                        seen[job_id] = job.version
                        yield f"event: job\ndata: {json.dumps(compact_view(job))}\n\n"
                for job_id in [i for i in seen if i not in jobs]:
                    del seen[job_id]
                    yield f"event: deleted\ndata: {json.dumps({'id': job_id})}\n\n"
        finally:
            manager.remove_listener(wake)

    return EventStreamResponse(stream(), headers={"Cache-Control": "no-cache"})
