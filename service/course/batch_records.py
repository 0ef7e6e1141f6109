"""A batch's records: its options (the budget and grading flags), where its reference comes from,
the record persisted in SQLite and served, and the in-memory Batch that guards it.

Reproducible regrades: a submission's seed derives from the batch seed and the student id, and
its job id from the batch id and the student id, so a rerun renders the same bits and a restart
finds the job it already made instead of rendering the submission twice.
"""
from __future__ import annotations

import hashlib
import threading
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from service.course.assignment import Assignment
from service.course.report import SubmissionRow

#: Batch jobs run below interactively posted jobs (priority 0) unless a batch says otherwise.
DEFAULT_BATCH_PRIORITY = -1


class BatchOptions(BaseModel):
    """The budget and grading options of one batch (the CLI flags, the form fields of POST
    /batches)."""
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: str | None = Field(None, max_length=200)
    spp: int | None = Field(None, ge=1, description="cap on each scene's samples per pixel")
    time_limit_s: float | None = Field(None, gt=0, description="budget per submission in "
                                       "core-seconds: the CPU time of its own tiles, whatever "
                                       "else runs")
    size: str | None = Field(None, pattern=r"^[1-9][0-9]{0,5}x[1-9][0-9]{0,5}$",
                             description="WxH: a larger image renders at the largest size that "
                                         "fits, aspect kept")
    target_error: float | None = Field(None, gt=0, description="stop once estimated relMSE <= this")
    seed: int = Field(0, ge=0, lt=2**63, description="batch seed; each submission's seed derives "
                                                     "from it and the student id")
    priority: int = Field(DEFAULT_BATCH_PRIORITY, ge=-100, le=100,
                          description="job priority of the batch's submissions (higher runs first)")
    tile_size: int | None = Field(None, ge=1, le=1024)
    pass_flip: float | None = Field(None, ge=0, le=1, description="FLIP at or below which a "
                                                                  "submission matches the reference")
    reference_job: str | None = Field(None, max_length=64,
                                      description="id of a job whose image is the reference")
    assignment: Assignment | None = Field(None, description="weighted tests, budget and "
                                          "reference (docs/assignment.schema.json); its budget "
                                          "and seed replace the flags'")

    def with_assignment(self, assignment: Assignment) -> "BatchOptions":
        """These options with an assignment's budget, seed, name and job reference in force."""
        b = assignment.budget
        update = {k: v for k, v in (("spp", b.spp), ("size", b.size), ("time_limit_s", b.time_limit_s),
                                    ("target_error", b.target_error)) if v is not None}
        update.update(assignment=assignment, seed=assignment.seed)
        if assignment.name and not self.name:
            update["name"] = assignment.name
        if assignment.reference and assignment.reference.job:
            update["reference_job"] = assignment.reference.job
        return self.model_copy(update=update)

    @property
    def own_scene(self) -> bool:
        """Each submission hands in its own render; paintfarm renders its scene as the reference."""
        a = self.assignment
        return bool(a and a.reference and a.reference.own_scene)

    def size_cap(self) -> tuple[int, int] | None:
        if not self.size:
            return None
        w, h = self.size.split("x")
        return int(w), int(h)


class Reference(BaseModel):
    """Where a batch's reference image comes from: a file (kept in the batch folder), a job, or
    each submission's own scene (own_scene: the submission's job is its reference)."""
    kind: Literal["file", "job", "own_scene"]
    path: str | None = None
    job_id: str | None = None


BatchStatus = Literal["queued", "running", "done", "canceled"]


class BatchRecord(BaseModel):
    """A batch as persisted (SQLite) and served."""
    id: str
    name: str
    status: BatchStatus = "running"
    owner: str | None = None
    created_at: float
    finished_at: float | None = None
    options: BatchOptions
    reference: Reference | None = None
    rows: list[SubmissionRow]
    #: Students whose output files are written (their row is final).
    written: list[str] = []
    #: Reruns per student (part of the job id, so each rerun is a job of its own).
    reruns: dict[str, int] = {}
    canceled: bool = False
    out_dir: str
    input_dir: str
    #: SHA-256 of every output file as written, by its path in out_dir: a restart checks them
    #: and writes again what is damaged or missing (BatchManager._check_files).
    files: dict[str, str] = {}


@dataclass
class Batch:
    record: BatchRecord
    lock: threading.RLock = field(default_factory=threading.RLock)
    version: int = 0
    thumbs: dict[str, np.ndarray | None] = field(default_factory=dict)
    report_version: int = -1
    zip_version: int = -1

    @property
    def id(self) -> str:
        return self.record.id

    def row(self, student: str) -> SubmissionRow:
        for r in self.record.rows:
            if r.student == student:
                return r
        raise KeyError(student)

    def replace_row(self, row: SubmissionRow) -> None:
        self.record.rows = [row if r.student == row.student else r for r in self.record.rows]


class BatchNotFound(KeyError):
    pass


def submission_seed(batch_seed: int, student: str) -> int:
    """The render seed of one submission: a hash of the batch seed and the student id."""
    digest = hashlib.sha256(f"paintfarm-batch\0{batch_seed}\0{student}".encode("utf-8",
                                                                           "surrogatepass")).digest()
    return int.from_bytes(digest[:8], "little") >> 1


def submission_share(owner: str | None, batch_id: str, student: str) -> str:
    """The fair-share group of one submission's tasks (workers.fairshare): its own, so the pool
    goes round the submissions by work done, whoever submitted what."""
    return f"{owner or ''}\0batch {batch_id}\0{student}"


def job_id(batch_id: str, student: str, rerun: int) -> str:
    digest = hashlib.sha256(student.encode("utf-8", "surrogatepass")).hexdigest()[:10]
    return f"{batch_id}-{digest}-{rerun}"

