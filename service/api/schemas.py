"""Request and response models of the HTTP API (separate create and public schemas)."""
from __future__ import annotations

from typing import Any

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, WithJsonSchema

from service.errors import ErrorBody, FieldError  # noqa: F401  (the API's schemas, re-exported)
from service.jobs.views import JobSummary, JobView, Progress  # noqa: F401  (re-exported)


class JobOptions(BaseModel):
    """How a job renders its scene: the fields of POST /jobs beside the scene (JSON fields, or
    form fields of a multipart POST)."""
    # Strict: true is not a priority, "5" is not a tile size (the schema says integer). A form's
    # fields are text: the multipart route validates them with strict=False.
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)

    tile_size: int | None = Field(None, ge=1, description="tile edge in pixels (default: setting)")
    priority: int = Field(0, ge=-100, le=100, description="higher runs first")
    time_limit_s: float | None = Field(None, gt=0, description="stop after this much render time")
    target_error: float | None = Field(None, gt=0, description="stop once estimated relMSE <= this")
    adaptive: bool | None = Field(None, description="allocate each pass's samples over the tiles "
                                  "where the error is; null: on when time_limit_s or target_error "
                                  "is set, off for a plain spp job (spp means spp)")
    name: str | None = Field(None, max_length=200)


class JobCreate(JobOptions):
    """POST /jobs body. The scene is validated by the tracer's scene format (tracer.scene)."""
    # Typed in the document (the Scene schema), checked by the tracer's own parser, whose
    # errors name scene fields the way the CLI names them.
    scene: Annotated[dict[str, Any], WithJsonSchema({"allOf": [{"$ref": "#/components/schemas/Scene"}]})] = \
        Field(description="the scene (schema also at GET /scene.schema.json)")


class Health(BaseModel):
    status: str
    backend: str
    workers: int
    worker_pids: list[int]
    worker_restarts: int = Field(description="worker processes replaced after dying")
    jobs: dict[str, int]
    auth: bool = Field(description="whether requests need a token")
    triangles: str = Field(default="", description="what triangles trace through: 'embree <version> "
                           "(<library>)', or 'float64 BVH (Embree unavailable: <why>)'")
