"""Request and response models of the HTTP API (separate create and public schemas)."""
from __future__ import annotations

from typing import Any

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, WithJsonSchema

from .records import ConvergencePoint, JobStatus, StopReason


class JobCreate(BaseModel):
    """POST /jobs body. The scene is validated by the tracer's scene format (tracer.scene)."""
    # Strict: true is not a priority, "5" is not a tile size (the schema says integer).
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)

    # Typed in the document (the Scene schema), checked by the tracer's own parser, whose
    # errors name scene fields the way the CLI names them.
    scene: Annotated[dict[str, Any], WithJsonSchema({"allOf": [{"$ref": "#/components/schemas/Scene"}]})] = \
        Field(description="the scene (schema also at GET /scene.schema.json)")
    tile_size: int | None = Field(None, ge=1, description="tile edge in pixels (default: setting)")
    priority: int = Field(0, ge=-100, le=100, description="higher runs first")
    time_limit_s: float | None = Field(None, gt=0, description="stop after this much render time")
    target_error: float | None = Field(None, gt=0, description="stop once estimated relMSE <= this")
    adaptive: bool | None = Field(None, description="allocate each pass's samples over the tiles "
                                  "where the error is; null: on when time_limit_s or target_error "
                                  "is set, off for a plain spp job (spp means spp)")
    name: str | None = Field(None, max_length=200)


class Progress(BaseModel):
    passes_done: int
    passes_total: int
    spp_done: int = Field(description="the passes' spp summed: with adaptive sampling the spp "
                          "of a uniform render of the same ray cost")
    spp_target: int
    spp_mean: float = Field(description="samples taken per pixel, averaged over the image")
    tiles_done: int = Field(description="tiles of the current pass")
    tiles_total: int
    fraction: float = Field(ge=0, le=1)


class JobSummary(BaseModel):
    """A job as GET /jobs lists it: everything but the convergence curve."""
    id: str
    name: str
    status: JobStatus
    owner: str | None = Field(description="token name of the submitter (null without tokens)")
    priority: int
    progress: Progress
    elapsed_s: float
    eta_s: float | None
    samples_per_s: float | None
    rays_per_s: float | None
    invalid_samples: int
    invalid_sample_records: list[list[int]] = Field(description="(x, y, sample) of the first few")
    error: str | None
    stop_reason: StopReason | None
    warnings: list[str]
    tile_size: int
    time_limit_s: float | None
    target_error: float | None
    adaptive: bool = Field(description="whether this job samples adaptively (the request's "
                           "adaptive, or its default)")
    created_at: float
    started_at: float | None
    finished_at: float | None
    updated_at: float
    links: dict[str, str]


class JobView(JobSummary):
    """A job with its convergence curve (GET /jobs/{id}, the POST answer, the SSE events)."""
    convergence: list[ConvergencePoint]


class FieldError(BaseModel):
    field: str = Field(description="where: body, scene.objects[3].radius, query.limit, ...")
    rule: str = Field(description="what was broken, e.g. must be > 0")


class ErrorBody(BaseModel):
    """Every 4xx answer of the service."""
    detail: list[FieldError]
    errors: list[str] = Field(description="the same as \"field: rule\" lines")


class Health(BaseModel):
    status: str
    backend: str
    workers: int
    worker_pids: list[int]
    worker_restarts: int = Field(description="worker processes replaced after dying")
    jobs: dict[str, int]
    auth: bool = Field(description="whether requests need a token")
