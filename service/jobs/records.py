"""The job record: one typed model shared by the store (persisted as its JSON), the job manager
(which updates it) and the API views (which read it), so the code and the OpenAPI document cannot
drift apart. Records written before a field existed load with that field's default."""
from __future__ import annotations

import hashlib
import json
from enum import Enum
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, PlainSerializer, PlainValidator, WithJsonSchema


class _Word(str, Enum):
    """An enum whose members are their words in text too: str() and f-strings give "done", not
    "JobStatus.done" (what a str mixin gives from Python 3.11 on), so CSV rows and messages that
    format a status read as before it was typed."""

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


class SceneText:
    """A job's scene, as validated (defaults filled in), held as its JSON text.

    Why text and not the dict it stands for: the service keeps every job in memory, and the
    cyclic garbage collector walks every container object each full collection, holding the
    GIL. A scene as dicts and lists is ~45 such objects (the room), the scene's model ~60 more;
    a burst of POSTs queues thousands of jobs, so their scenes made most of what the collector
    walked (service.api.runtime) and its pauses the tail of POST /jobs. A string is not walked.
    The text is what the record persists, verbatim (JobRecord.to_json), and what
    GET /jobs/{id}/scene.json answers; as_dict() parses it for the few who need the tree."""
    __slots__ = ("text",)

    def __init__(self, text: str):
        self.text = text

    @classmethod
    def of(cls, value) -> "SceneText":
        """From a record's JSON (a dict) or a scene's JSON text."""
        if isinstance(value, SceneText):
            return value
        if isinstance(value, str):
            return cls(value)
        if isinstance(value, dict):
            return cls(json.dumps(value, separators=(",", ":")))
        raise ValueError("scene: must be a JSON object")

    def as_dict(self) -> dict[str, Any]:
        return json.loads(self.text)

    @property
    def digest(self) -> str:
        """SHA-256 of the text: the same scene gives the same text (the model's field order)."""
        return hashlib.sha256(self.text.encode()).hexdigest()

    def __eq__(self, other) -> bool:
        return isinstance(other, SceneText) and other.text == self.text

    def __hash__(self) -> int:
        return hash(self.text)

    def __repr__(self) -> str:
        return f"SceneText({self.text[:60]!r}{'...' if len(self.text) > 60 else ''})"


#: The record's scene field: a JSON object to the outside (the store, model_dump, schemas), one
#: SceneText inside.
SceneField = Annotated[SceneText, PlainValidator(SceneText.of),
                       PlainSerializer(SceneText.as_dict, return_type=dict[str, Any]),
                       WithJsonSchema({"type": "object"})]


class JobStatus(_Word):
    queued = "queued"
    running = "running"
    done = "done"
    failed = "failed"
    canceled = "canceled"


FINISHED = {JobStatus.done, JobStatus.failed, JobStatus.canceled}
#: Queued or running: what counts against a caller's quota of jobs at once.
ACTIVE = {JobStatus.queued, JobStatus.running}


class StopReason(_Word):
    spp = "spp"                    # reached the requested samples per pixel
    target_error = "target_error"  # the estimated relMSE fell to the target
    time_limit = "time_limit"      # the render time limit was reached
    core_budget = "core_budget"    # the job's own core-seconds reached its budget (batches)
    canceled = "canceled"
    failed = "failed"


class ConvergencePoint(BaseModel):
    """The film's own error estimate after one pass."""
    elapsed_s: float = Field(description="render time when the pass landed")
    spp: int = Field(description="samples per pixel so far")
    relmse: float | None = Field(description="estimated relative MSE; null before it can be "
                                             "estimated (one sample)")
    rmse: float | None = Field(description="estimated root-mean-square error")


class JobRecord(BaseModel):
    # Mutable and not validated on assignment: the manager updates it under the job's lock.
    model_config = ConfigDict(extra="ignore")

    id: str
    name: str
    status: JobStatus = JobStatus.queued
    owner: str | None = Field(None, description="token name of the submitter; null when the "
                                                "service runs without tokens")
    priority: int = 0
    created_at: float
    started_at: float | None = None
    finished_at: float | None = None
    updated_at: float
    scene: SceneField
    tile_size: int
    time_limit_s: float | None = None
    #: Budget of core-seconds (the CPU time of the job's own tiles): a batch's time budget, the
    #: same whatever else shares the pool. Stops at the pass boundary nearest it.
    core_seconds_limit: float | None = None
    target_error: float | None = None
    #: The request's adaptive option: None means on with a time limit or a target error.
    adaptive: bool | None = None
    spp_target: int
    spp_done: int = 0
    #: Samples taken per pixel, averaged over the image (Film.mean_spp).
    spp_mean: float = 0.0
    passes_done: int = 0
    passes_total: int
    elapsed_s: float = 0.0
    #: Sum of the CPU times of every tile task that came back (TileResult.cpu_seconds; the
    #: probe's too, and tiles of a pass the job stopped before landing): what the job cost the
    #: pool (the daily quota and core_seconds_limit count it).
    core_seconds: float = 0.0
    #: The fair-share group the job's tasks are queued under (workers.fairshare); None: its
    #: owner. A batch gives each submission its own, so submissions share the pool evenly.
    share: str | None = None
    #: The split of its passes into tasks (workers.split), probed once and kept so a resumed
    #: job cuts its tasks as before: the tile side, the most spp a pass gives a tile (None: as
    #: scheduled), and the probe's rays per sample.
    split_tile_size: int | None = None
    split_pass_spp: int | None = None
    rays_per_sample: float | None = None
    #: The probe's CPU microseconds per sample: each task's weight in the fair share.
    cpu_us_per_sample: float | None = None
    samples: int = 0
    rays: int = 0
    invalid_samples: int = 0
    invalid_sample_records: list[list[int]] = []
    error: str | None = None
    stop_reason: StopReason | None = None
    warnings: list[str] = []
    convergence: list[ConvergencePoint] = []
    def to_json(self) -> str:
        """The record as JSON, for the store: the scene's text spliced in as it is, not parsed
        and written again at every save (a record is saved after every pass)."""
        rest = self.model_dump_json(exclude={"scene"})
        return f'{rest[:-1]},"scene":{self.scene.text}}}'

    @property
    def samples_adaptively(self) -> bool:
        """The adaptive option resolved: a job with a time limit or a target error spends its
        samples where the error is; a plain spp job stays uniform."""
        if self.adaptive is not None:
            return self.adaptive
        return (self.time_limit_s is not None or self.target_error is not None
                or self.core_seconds_limit is not None)

    #: When the current image landed (the image's Last-Modified).
    image_at: float | None = None
    #: SHA-256 of the film file (jobs/<id>/film.npz) as last written: a restart checks the file
    #: against it (tracer.durable). None before the first pass, or for a record from before.
    film_sha256: str | None = None
    #: SHA-256 of each file in scene_dir (by its path there) when the job was made: a job that
    #: must render again refuses a scene whose files changed (it would not be the same image).
    scene_files: dict[str, str] = {}
    #: Set while a finished job renders again because its film was lost: the spp after each of
    #: its passes then (its convergence curve), replayed exactly, so the image is the same bits
    #: whatever time limit or adaptive allocation shaped those passes; replay_stop is the stop
    #: reason it had.
    replay_spp: list[int] = []
    replay_stop: StopReason | None = None
    #: The folder the scene's mesh files resolve in (a batch submission's), so a restart can
    #: load them again; None for a scene posted as JSON (inline meshes only).
    scene_dir: str | None = None
