"""/health (open without a token) and /scene.schema.json."""
import json

from fastapi import APIRouter, Request

import tracer

from service.api.deps import Manager
from service.jobs.manager import JobStatus
from service.api.media import SchemaJSONResponse
from service.api.scene_schema import scene_json_schema
from service.api.schemas import Health

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health)
def health(manager: Manager, request: Request):
    backend = manager.backend
    counts = {s.value: 0 for s in JobStatus}
    for job in manager.list():
        counts[job.status.value] += 1
    return Health(status="ok", backend=backend.name, workers=backend.size,
                  worker_pids=backend.pids(), worker_restarts=backend.crashes, jobs=counts,
                  auth=request.app.state.tokens.enabled, triangles=tracer.triangle_backend())


@router.get("/scene.schema.json", tags=["scene"], response_class=SchemaJSONResponse,
            responses={200: {"content": {"application/schema+json": {"schema": {"type": "object"}}},
                             "description": "JSON Schema (draft 2020-12) of the scene format"}})
async def scene_schema(request: Request):
    """The scene format as a JSON Schema, with this service's limits: point an editor at it
    (also shipped as docs/scene.schema.json). Open without a token."""
    return SchemaJSONResponse(json.dumps(scene_json_schema(request.app.state.settings)))
