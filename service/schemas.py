"""Request and response models of the HTTP API (separate create and public schemas)."""
from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class JobCreate(BaseModel):
    """POST /jobs body. The scene is validated by the tracer's scene format (tracer.scene)."""
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    scene: dict[str, Any]
    tile_size: int | None = Field(None, ge=1, description="tile edge in pixels (default: setting)")
    priority: int = Field(0, ge=-100, le=100, description="higher runs first")
    time_limit_s: float | None = Field(None, gt=0, description="stop after this much render time")
    target_error: float | None = Field(None, gt=0, description="stop once estimated relMSE <= this")
    name: str | None = Field(None, max_length=200)


class Progress(BaseModel):
    passes_done: int
    passes_total: int
    spp_done: int
    spp_target: int
    tiles_done: int = Field(description="tiles of the current pass")
    tiles_total: int
    fraction: float = Field(ge=0, le=1)


class ConvergencePoint(BaseModel):
    elapsed_s: float
    spp: int
    relmse: float | None
    rmse: float | None


class JobView(BaseModel):
    id: str
    name: str
    status: str = Field(description="queued | running | done | failed | canceled")
    priority: int
    progress: Progress
    elapsed_s: float
    eta_s: float | None
    samples_per_s: float | None
    rays_per_s: float | None
    invalid_samples: int
    invalid_sample_records: list[list[int]] = Field(description="(x, y, sample) of the first few")
    error: str | None
    stop_reason: str | None
    warnings: list[str]
    convergence: list[ConvergencePoint]
    tile_size: int
    time_limit_s: float | None
    target_error: float | None
    created_at: float
    started_at: float | None
    finished_at: float | None
    updated_at: float
    links: dict[str, str]


class Health(BaseModel):
    status: str
    backend: str
    workers: int
    worker_pids: list[int]
    worker_restarts: int = Field(description="worker processes replaced after dying")
    jobs: dict[str, int]
