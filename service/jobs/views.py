"""Job records -> the public JobSummary (lists) and JobView (one job): a job's shape, as the API,
the SSE events and a batch's records all show it."""
from __future__ import annotations

from pydantic import BaseModel, Field

from service.jobs import denoise
from service.jobs.manager import FINISHED, Job, JobStatus, StopReason, eta_seconds
from service.jobs.records import ConvergencePoint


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
    core_seconds: float = Field(description="CPU time the job's landed tiles took, summed over "
                                            "cores")
    core_seconds_limit: float | None = Field(description="budget of core-seconds (batches): the "
                                             "job stops at the pass boundary nearest it")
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
    files: dict[str, str] = Field(description="the files the scene came with (a multipart POST "
                                  "or a batch submission), by their path in the scene's folder: "
                                  "each one's SHA-256; empty for a scene posted as JSON")


def _fields(job: Job) -> dict:
    rec = job.record
    pixels = job.pixels
    running = job.status == JobStatus.running
    tiles_done = job.tiles_done if running else 0
    tiles_total = job.tiles_total if running else 0
    spp_target = rec.spp_target
    fraction = 1.0 if job.status in FINISHED and rec.stop_reason not in \
        (StopReason.canceled, StopReason.failed) else rec.spp_done / spp_target
    if running and tiles_total and rec.spp_done < spp_target:
        fraction += (tiles_done / tiles_total) * job.pass_spp / spp_target
    elapsed = rec.elapsed_s
    base = f"/jobs/{rec.id}"
    denoised = {"image_denoised_png": f"{base}/denoised.png"} if denoise.available() else {}
    return dict(
        id=rec.id, name=rec.name, status=rec.status, owner=rec.owner, priority=rec.priority,
        progress=Progress(passes_done=rec.passes_done, passes_total=rec.passes_total,
                          spp_done=rec.spp_done, spp_target=spp_target,
                          spp_mean=round(rec.spp_mean, 3), tiles_done=tiles_done,
                          tiles_total=tiles_total, fraction=min(1.0, fraction)),
        elapsed_s=round(elapsed, 4), eta_s=eta_seconds(job),
        samples_per_s=rec.spp_done * pixels / elapsed if elapsed > 0 else None,
        rays_per_s=rec.rays / elapsed if elapsed > 0 else None,
        invalid_samples=rec.invalid_samples,
        invalid_sample_records=rec.invalid_sample_records, error=rec.error,
        stop_reason=rec.stop_reason, warnings=rec.warnings,
        tile_size=rec.tile_size, time_limit_s=rec.time_limit_s, target_error=rec.target_error,
        core_seconds=round(rec.core_seconds, 4), core_seconds_limit=rec.core_seconds_limit,
        adaptive=rec.samples_adaptively,
        created_at=rec.created_at, started_at=rec.started_at, finished_at=rec.finished_at,
        updated_at=rec.updated_at,
        links={"self": base, "image_exr": f"{base}/image.exr", "image_png": f"{base}/image.png",
               "events": f"{base}/events", "convergence_csv": f"{base}/convergence.csv",
               "convergence_json": f"{base}/convergence.json", "scene": f"{base}/scene.json", **denoised})


def job_summary(job: Job) -> JobSummary:
    return JobSummary(**_fields(job))


def job_view(job: Job) -> JobView:
    return JobView(**_fields(job), convergence=list(job.record.convergence),
                   files=dict(job.record.scene_files))
