"""Batches: a course's submissions rendered as jobs of the one pool, with a report per student.

A batch is a layer above jobs (DESIGN.md): it creates, watches and cancels jobs through the
JobManager's public methods and never reaches into them. A submission that fails validation never
becomes a job; it is a row with its errors. Every valid submission is one job, so batches share
the pool, its fairness and its fault handling with every other job, and a restarted service
resumes their jobs like any other.

Reproducible regrades: a submission's seed derives from the batch seed and the student id, and
its job id from the batch id and the student id, so a rerun renders the same bits and a restart
finds the job it already made instead of rendering the submission twice.
"""
from __future__ import annotations

import hashlib
import json
import logging
import shutil
import threading
import time
import uuid
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from tracer import (SceneError, check_file, compile_scene, parse_scene, sha256_file,
                    write_durably)

from service.course import grading
from service.course.assignment import Assignment, scene_features
from service.course.bias import bias_test

from service.course import report
from service.config import BIAS_BLOCK_PX, STUDENT_REFERENCE_SPP, Settings
from service.jobs.manager import FINISHED, JobConflict, JobManager, JobNotFound, JobStatus
from service.jobs.limits import scene_errors, scene_limits
from service.course.report import SubmissionRow
from service.jobs.store import Store
from service.course.submissions import BatchInputError, Submission, read_submissions
from service.jobs.job_files import scene_data
from service.jobs.uploads import UploadRefused

log = logging.getLogger("paintfarm")
from service.jobs.views import job_view

#: How often the watcher looks at a batch's jobs.
WATCH_INTERVAL_S = 0.25
#: Thumbnails kept in memory for the contact sheet are at most this many pixels wide or high.
THUMBNAIL_PX = 128
#: Batch jobs run below interactively posted jobs (priority 0) unless a batch says otherwise.
DEFAULT_BATCH_PRIORITY = -1


class BatchOptions(BaseModel):
    """The budget and grading options of one batch (the CLI flags, the form fields of POST
    /batches)."""
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: str | None = Field(None, max_length=200)
    spp: int | None = Field(None, ge=1, description="cap on each scene's samples per pixel")
    time_limit_s: float | None = Field(None, gt=0, description="render time limit per submission")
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


def _job_id(batch_id: str, student: str, rerun: int) -> str:
    digest = hashlib.sha256(student.encode("utf-8", "surrogatepass")).hexdigest()[:10]
    return f"{batch_id}-{digest}-{rerun}"


def _capped_size(w: int, h: int, cap: tuple[int, int]) -> tuple[int, int]:
    scale = min(cap[0] / w, cap[1] / h)
    return max(1, round(w * scale)), max(1, round(h * scale))


@dataclass
class Prepared:
    scene: object | None        # tracer.Scene, as it will render
    errors: list[str]
    notes: list[str]
    warnings: list[str]
    features: dict | None = None
    #: The student's own render (own_scene assignments), copied with the submission.
    student_image: Path | None = None


#: A student's own render beside its scene: the first of these names found in the folder.
STUDENT_IMAGE_NAMES = ("image.exr", "render.exr", "image.png", "render.png")


def student_image(folder: Path | None) -> Path | None:
    if folder is None:
        return None
    for name in STUDENT_IMAGE_NAMES:
        if (folder / name).is_file():
            return folder / name
    found = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in (".exr", ".png"))
    return found[0] if found else None


def _plain(value):
    """An enum's value (the job record's statuses are enums; a report row holds words)."""
    return getattr(value, "value", value)


def prepare(sub: Submission, options: BatchOptions, settings: Settings) -> Prepared:
    """One submission as the scene that will render (budget applied, seed derived), or its
    errors: every error as "field: rule", as /jobs reports them."""
    if sub.errors or sub.scene_file is None:
        return Prepared(None, sub.errors or ["submission: no scene file"], [], [])
    try:
        data = scene_data(sub.scene_file.read_bytes())
    except UploadRefused as err:
        return Prepared(None, err.errors, [], [])
    base = sub.scene_file.parent
    try:
        scene = parse_scene(data, base_dir=base)
    except SceneError as err:
        return Prepared(None, scene_errors(err), [], [])
    notes = []
    data = scene.model_dump(mode="json")
    r = data["render"]
    image_file = None
    if options.own_scene:
        # The job renders the reference of the student's scene: at the reference's spp, at the
        # scene's own size (the student's image must be compared pixel for pixel).
        image_file = student_image(sub.scene_file.parent)
        if image_file is None:
            return Prepared(None, ["submission: no render (expected image.exr, or image.png in "
                                   "sRGB, beside the scene)"], [], [])
        r["spp"] = options.spp or STUDENT_REFERENCE_SPP
        notes.append(f"reference of the student's scene rendered at {r['spp']} spp")
    elif options.spp is not None and r["spp"] > options.spp:
        notes.append(f"spp capped from {r['spp']} to {options.spp} (--spp {options.spp})")
        r["spp"] = options.spp
    cap = None if options.own_scene else options.size_cap()
    if cap and (r["width"] > cap[0] or r["height"] > cap[1]):
        w, h = _capped_size(r["width"], r["height"], cap)
        notes.append(f"size capped from {r['width']}x{r['height']} to {w}x{h} (--size {options.size})")
        r["width"], r["height"] = w, h
    r["seed"] = submission_seed(options.seed, sub.student)
    try:
        scene = parse_scene(data, base_dir=base)
    except SceneError as err:
        return Prepared(None, scene_errors(err), notes, [])
    over = scene_limits(scene, settings)
    if over:
        return Prepared(None, over, notes, [])
    return Prepared(scene, [], notes, list(compile_scene(scene).warnings), scene_features(scene),
                    image_file)


def thumbnail(image: np.ndarray) -> np.ndarray:
    """A box-filtered copy at most THUMBNAIL_PX on a side (linear radiance)."""
    h, w = image.shape[:2]
    step = max(1, -(-max(h, w) // THUMBNAIL_PX))
    hh, ww = h // step * step or h, w // step * step or w
    if step == 1 or hh < step or ww < step:
        return image.copy()
    return image[:hh, :ww].reshape(hh // step, step, ww // step, step, 3).mean(axis=(1, 3))


class BatchManager:
    """Batches over one JobManager. The CLI runs one in-process; the service holds one."""

    def __init__(self, settings: Settings, jobs: JobManager, store: Store):
        self.settings = settings
        self.jobs = jobs
        self.store = store
        self._batches: dict[str, Batch] = {}
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._references: dict[str, np.ndarray | None] = {}
        for data in store.load_batches():
            self._restore(data)
        self._watcher = threading.Thread(target=self._watch, name="batch-watcher", daemon=True)
        self._watcher.start()

    # --- creation -------------------------------------------------------------------------------
    def create(self, source: Path | None, options: BatchOptions, *, owner: str | None = None,
               scenes: list[tuple[str, dict]] | None = None, out_dir: Path | None = None,
               reference_file: Path | None = None, reference_scene=None) -> Batch:
        """Read the submissions (a folder or zip at source, or (student, scene) pairs), validate
        each, and queue one job per valid submission. Raises BatchInputError when the batch
        itself cannot run."""
        batch_id = uuid.uuid4().hex[:12]
        root = self.store.batch_dir(batch_id)
        input_dir = root / "input"
        out = Path(out_dir) if out_dir else root / "out"
        try:
            if scenes is not None:
                subs = self._write_json_submissions(scenes, input_dir)
            else:
                subs = read_submissions(Path(source), input_dir, self.settings)
            reference = self._reference(batch_id, root, options, reference_file, reference_scene,
                                        owner)
        except BaseException:
            shutil.rmtree(root, ignore_errors=True)
            raise
        rows, jobs = [], []
        for sub in subs:
            prep = prepare(sub, options, self.settings)
            if prep.errors:
                rows.append(SubmissionRow(student=sub.student, status="invalid", errors=prep.errors,
                                          notes=prep.notes))
                continue
            job_id = _job_id(batch_id, sub.student, 0)
            rows.append(SubmissionRow(student=sub.student, status="queued", job_id=job_id,
                                      notes=prep.notes, warnings=prep.warnings,
                                      width=prep.scene.render.width, height=prep.scene.render.height,
                                      features=prep.features,
                                      student_image=prep.student_image is not None))
            jobs.append((sub, prep, job_id))
        record = BatchRecord(id=batch_id, name=options.name or f"batch {batch_id}", owner=owner,
                             created_at=time.time(), options=options, reference=reference,
                             rows=rows, out_dir=str(out), input_dir=str(input_dir))
        batch = Batch(record)
        # Persist the batch (with every job id) before its jobs exist: a restart in between
        # creates the missing jobs under the same ids, never a second copy.
        self.store.save_batch(batch_id, record.created_at, record.model_dump_json())
        # Held while the jobs are made: the watcher must not look for a job not yet created.
        with batch.lock:
            with self._lock:
                self._batches[batch_id] = batch
            for sub, prep, job_id in jobs:
                self._submit_job(batch, sub.student, prep, job_id)
            self._write_invalid_rows(batch)
        return batch

    def _write_json_submissions(self, scenes: list[tuple[str, dict]], input_dir: Path) -> list[Submission]:
        """JSON submissions become files like a zip's, so both take one path from here on."""
        subs, seen = [], set()
        for student, scene in scenes:
            if student in seen:
                subs.append(Submission(student, errors=[f"student: {student!r} submitted twice"]))
                continue
            seen.add(student)
            folder = input_dir / report.student_dirname(student)
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / "scene.json"
            path.write_text(json.dumps(scene), encoding="utf-8")
            subs.append(Submission(student, folder=folder, scene_file=path))
        if not subs:
            raise BatchInputError(["submissions: must hold at least one submission"])
        if len(subs) > self.settings.batch_max_submissions:
            raise BatchInputError([f"submissions: {len(subs)} exceed the limit of "
                                   f"{self.settings.batch_max_submissions} (setting "
                                   f"PAINTFARM_BATCH_MAX_SUBMISSIONS)"])
        return subs

    def _reference(self, batch_id: str, root: Path, options: BatchOptions, reference_file,
                   reference_scene, owner: str | None) -> Reference | None:
        if options.own_scene:
            return Reference(kind="own_scene")
        if reference_file is not None:
            try:
                image = grading.load_reference(reference_file)
            except (grading.ReferenceImageError, OSError, ValueError) as err:
                raise BatchInputError([f"reference: {err}"]) from None
            root.mkdir(parents=True, exist_ok=True)
            write_durably(root / "reference.npy", lambda tmp: np.save(tmp, image))
            self._references[batch_id] = image
            return Reference(kind="file", path=str(root / "reference.npy"))
        if reference_scene is not None:
            data = reference_scene.model_dump(mode="json")
            data["render"]["spp"] = self.settings.batch_reference_spp
            scene = parse_scene(data)
            over = scene_limits(scene, self.settings, "reference")
            if over:
                raise BatchInputError(over)
            job = self.jobs.create(scene, f"batch {batch_id}: reference", options.priority + 1,
                                   options.tile_size, None, None, [], owner=owner,
                                   job_id=f"{batch_id}-reference")
            return Reference(kind="job", job_id=job.id)
        if options.reference_job is not None:
            try:
                self.jobs.get(options.reference_job)
            except JobNotFound:
                raise BatchInputError([f"reference_job: no job {options.reference_job!r}"]) from None
            return Reference(kind="job", job_id=options.reference_job)
        return None

    def _submit_job(self, batch: Batch, student: str, prep: Prepared, job_id: str) -> None:
        o = batch.record.options
        self.jobs.create(prep.scene, f"{batch.record.name}: {student}", o.priority, o.tile_size,
                         o.time_limit_s, o.target_error, prep.warnings, owner=batch.record.owner,
                         job_id=job_id, scene_dir=str(self._scene_dir(batch, student)))

    def _scene_dir(self, batch: Batch, student: str) -> Path:
        return Path(batch.record.input_dir) / report.student_dirname(student)

    def _stored_submission(self, batch: Batch, student: str,
                           errors: list[str] | None = None) -> Submission:
        """A submission read again from the batch's copy of its files (rerun, restart). Without
        exactly one scene file it carries errors (prepare's own "no scene file" when None)."""
        folder = self._scene_dir(batch, student)
        scene_files = sorted(folder.rglob("*.json")) if folder.is_dir() else []
        if len(scene_files) == 1:
            return Submission(student, folder=folder, scene_file=scene_files[0])
        return Submission(student, folder=folder, errors=list(errors or []))

    # --- queries --------------------------------------------------------------------------------
    def get(self, batch_id: str) -> Batch:
        try:
            return self._batches[batch_id]
        except KeyError:
            raise BatchNotFound(batch_id) from None

    def list(self) -> list[Batch]:
        with self._lock:
            return sorted(self._batches.values(), key=lambda b: -b.record.created_at)

    def progress(self, batch: Batch) -> tuple[float, float | None]:
        """(fraction done in [0, 1], ETA seconds or None), from the jobs' own progress."""
        rows = batch.record.rows
        if not rows:
            return 1.0, 0.0
        total, eta = 0.0, 0.0
        for r in rows:
            if r.student in batch.record.written or r.status == "invalid":
                total += 1.0
                continue
            try:
                view = job_view(self.jobs.get(r.job_id))
            except JobNotFound:
                continue
            total += view.progress.fraction
            eta = None if eta is None or view.eta_s is None else eta + view.eta_s
        fraction = total / len(rows)
        if batch.record.status in ("done", "canceled"):
            return 1.0, 0.0
        # Jobs run side by side on one pool: the sum of their ETAs over-counts by the number
        # running at once.
        parallel = max(1, min(self.settings.max_running_jobs,
                              sum(r.status == "running" for r in rows)))
        return min(1.0, fraction), None if eta is None else eta / parallel

    # --- control ----------------------------------------------------------------------------------
    def cancel(self, batch_id: str) -> Batch:
        batch = self.get(batch_id)
        with batch.lock:
            if batch.record.status in ("done", "canceled"):
                raise JobConflict(f"batch {batch_id} is already {batch.record.status}")
            batch.record.canceled = True
            for r in batch.record.rows:
                if r.job_id and r.student not in batch.record.written:
                    try:
                        self.jobs.cancel(r.job_id)
                    except (JobConflict, JobNotFound):
                        pass
            self._changed(batch)
        return batch

    def rerun(self, batch_id: str, student: str) -> Batch:
        """Render one submission again (validated again from its stored files): the same seed,
        so the same image, bit for bit."""
        batch = self.get(batch_id)
        with batch.lock:
            try:
                row = batch.row(student)
            except KeyError:
                raise KeyError(student) from None
            if row.status not in report.FINISHED_STATUSES or (row.job_id and student not in
                                                              batch.record.written and
                                                              row.status != "invalid"):
                raise JobConflict(f"submission {student!r} is still {row.status}")
            prep = prepare(self._stored_submission(batch, student, row.errors),
                           batch.record.options, self.settings)
            n = batch.record.reruns.get(student, 0) + 1
            batch.record.reruns[student] = n
            batch.record.written = [s for s in batch.record.written if s != student]
            batch.record.canceled = False
            batch.record.status = "running"
            batch.record.finished_at = None
            if prep.errors:
                batch.replace_row(SubmissionRow(student=student, status="invalid",
                                                errors=prep.errors, notes=prep.notes))
                self._write_row(batch, batch.row(student), None, None)
            else:
                job_id = _job_id(batch.id, student, n)
                batch.replace_row(SubmissionRow(student=student, status="queued", job_id=job_id,
                                                notes=prep.notes, warnings=prep.warnings,
                                                width=prep.scene.render.width,
                                                height=prep.scene.render.height,
                                                features=prep.features,
                                                student_image=prep.student_image is not None))
                self._persist(batch)
                self._submit_job(batch, student, prep, job_id)
            self._changed(batch)
        return batch

    def regrade(self, batch_id: str, assignment: Assignment) -> list:
        """Score a finished batch again under another assignment (tests, points, thresholds),
        rendering nothing; returns whose score moved (service.course.regrade.Moved)."""
        from service.course import regrade
        batch = self.get(batch_id)
        with batch.lock:
            rec = batch.record
            if rec.status not in ("done", "canceled"):
                raise JobConflict(f"batch {batch_id} is still {rec.status}: regrade it once done")
            new_rows, moved, _ = regrade.rescore(rec.rows, assignment)
            for old, row in zip(rec.rows, new_rows):
                if row != old and row.student in rec.written:
                    folder = report.student_dirname(row.student)
                    regrade.write_student_files(Path(rec.out_dir) / folder, row, assignment)
                    # The files changed on purpose: keep their new checksums (else the next
                    # start would take them for damaged ones).
                    self._keep_checksums(batch, [
                        Path(rec.out_dir) / name for name in rec.files
                        if name.startswith(folder + "/") and (Path(rec.out_dir) / name).is_file()])
            rec.rows = new_rows
            rec.options = rec.options.model_copy(update={"assignment": assignment})
            self._changed(batch)
            self._write_report(batch)
            regrade.write_moved(Path(rec.out_dir) / "moved.csv", moved)
        return moved

    def shutdown(self, timeout_s: float | None = None) -> None:
        """Stop watching within timeout_s (settings.stop_deadline_s): what was written stays."""
        self._stopping.set()
        self._watcher.join(timeout=self.settings.stop_deadline_s if timeout_s is None else timeout_s)

    def wait(self, batch_id: str, timeout: float | None = None, on_change=None) -> Batch:
        """Block until the batch is finished (for the CLI); on_change(batch) after each change."""
        batch = self.get(batch_id)
        deadline = None if timeout is None else time.monotonic() + timeout
        seen = -1
        while batch.record.status not in ("done", "canceled"):
            if on_change and batch.version != seen:
                seen = batch.version
                on_change(batch)
            if deadline is not None and time.monotonic() > deadline:
                break
            time.sleep(0.1)
        if on_change:
            on_change(batch)
        return batch

    # --- output files -------------------------------------------------------------------------------
    def report_files(self, batch_id: str) -> Path:
        """The batch's output folder with report.csv, report.json, contact_sheet.png and
        index.html up to date."""
        batch = self.get(batch_id)
        with batch.lock:
            if batch.report_version != batch.version:
                self._write_report(batch)
            return Path(batch.record.out_dir)

    def report_file(self, batch_id: str, name: str) -> bytes:
        """One report file's current bytes, read under the batch's lock: a request that streamed
        the file from disk could meet another request rewriting it."""
        batch = self.get(batch_id)
        with batch.lock:
            return (self.report_files(batch_id) / name).read_bytes()

    def results_zip(self, batch_id: str) -> Path:
        """Every output file of the batch in one zip (rebuilt when the batch changed)."""
        batch = self.get(batch_id)
        out = self.report_files(batch_id)
        target = self.store.batch_dir(batch_id) / "results.zip"
        with batch.lock:
            if batch.zip_version != batch.version or not target.exists():
                tmp = target.with_suffix(".tmp")
                with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
                    for path in sorted(out.rglob("*")):
                        if path.is_file():
                            zf.write(path, path.relative_to(out).as_posix())
                tmp.replace(target)
                batch.zip_version = batch.version
        return target

    def _write_report(self, batch: Batch) -> None:
        rec = batch.record
        self._ensure_thumbnails(batch)
        self._integrity(batch)
        written = report.write_report(rec.out_dir, rec.rows, batch.thumbs, title=rec.name,
                                      options=self.options_view(batch),
                                      max_score=report.assignment_of(
                                          rec.options.assignment, with_reference=rec.reference is not None,
                                          pass_flip=rec.options.pass_flip).max_score)
        self._keep_checksums(batch, written)
        batch.report_version = batch.version
        self._persist(batch)

    @staticmethod
    def _keep_checksums(batch: Batch, paths: list[Path]) -> None:
        out = Path(batch.record.out_dir)
        for path in paths:
            batch.record.files[path.relative_to(out).as_posix()] = sha256_file(path)

    def _check_files(self, batch: Batch) -> None:
        """At start: every output file the record kept a checksum of, checked. A student's damaged
        or missing file is logged and the student's files written again (from the job's film,
        or once its job renders again); damaged report files are written again now."""
        rec = batch.record
        out = Path(rec.out_dir)
        bad_students, bad_report = set(), []
        for name, digest in rec.files.items():
            why = check_file(out / name, digest)
            if why is None:
                continue
            log.error("batch %s: %s is %s; writing it again", rec.id, out / name, why)
            if "/" in name:
                bad_students.add(name.split("/", 1)[0])
            else:
                bad_report.append(name)
        for row in rec.rows:
            if report.student_dirname(row.student) in bad_students and row.student in rec.written:
                rec.written.remove(row.student)
                if row.job_id is None:  # invalid: nothing to render, its results.json now
                    self._write_row(batch, row, None, None)
                elif rec.status == "done":
                    rec.status = "running"  # the watcher writes it once its job has an image
        if bad_report and rec.status in ("done", "canceled"):
            self._write_report(batch)
        if bad_students or bad_report:
            self._persist(batch)

    def _integrity(self, batch: Batch) -> None:
        """Each row's integrity hints, from the scenes as rendered and the thumbnails."""
        from service.course import integrity
        rec = batch.record
        scenes = {}
        for row in rec.rows:
            path = Path(rec.out_dir) / report.student_dirname(row.student) / "scene.json"
            if row.student in rec.written and path.is_file():
                try:
                    scenes[row.student] = json.loads(path.read_text(encoding="utf-8"))
                except ValueError:
                    continue
        hints = integrity.find(scenes, {s: t for s, t in batch.thumbs.items() if t is not None})
        rec.rows = [r.model_copy(update={"integrity": hints.get(r.student, [])}) for r in rec.rows]

    def options_view(self, batch: Batch) -> dict:
        o = batch.record.options.model_dump()
        o["reference"] = batch.record.reference is not None
        return o

    def _ensure_thumbnails(self, batch: Batch) -> None:
        """After a restart the thumbnails come back from the written EXR files."""
        for student in batch.record.written:
            if student not in batch.thumbs:
                path = Path(batch.record.out_dir) / report.student_dirname(student) / "image.exr"
                try:
                    from tracer import read_image
                    batch.thumbs[student] = thumbnail(read_image(path))
                except Exception:
                    batch.thumbs[student] = None

    def _write_row(self, batch: Batch, row: SubmissionRow, image, scene: dict | None,
                   grade=None, reference=None) -> None:
        rec = batch.record
        with_ref = rec.reference is not None
        row = report.score(report.apply_grade(row, grade), with_reference=with_ref,
                           pass_flip=rec.options.pass_flip, assignment=rec.options.assignment)
        folder = report.student_dirname(row.student)
        written = report.write_submission(Path(rec.out_dir) / folder, row, image, scene, grade,
                                          with_reference=with_ref, pass_flip=rec.options.pass_flip,
                                          assignment=rec.options.assignment,
                                          reference=reference if grade is not None else None)
        rec.files = {k: v for k, v in rec.files.items() if not k.startswith(folder + "/")}
        self._keep_checksums(batch, written)
        batch.replace_row(row)
        batch.thumbs[row.student] = thumbnail(image) if image is not None else None
        if row.student not in rec.written:
            rec.written.append(row.student)

    def _write_invalid_rows(self, batch: Batch) -> None:
        with batch.lock:
            for row in batch.record.rows:
                if row.status == "invalid" and row.student not in batch.record.written:
                    self._write_row(batch, row, None, None)
            self._changed(batch)

    # --- watching ------------------------------------------------------------------------------------
    def _watch(self) -> None:
        while not self._stopping.wait(WATCH_INTERVAL_S):
            for batch in self.list():
                if batch.record.status in ("done", "canceled"):
                    continue
                try:
                    self._update(batch)
                except Exception as err:  # one broken batch must not stop the others
                    with batch.lock:
                        batch.record.status = "canceled"
                        batch.record.finished_at = time.time()
                        for r in batch.record.rows:
                            if r.student not in batch.record.written:
                                r.errors.append(f"batch: {type(err).__name__}: {err}")
                        self._changed(batch)

    def _reference_image(self, batch: Batch) -> tuple[bool, np.ndarray | None]:
        """(ready, image): ready is False while a reference job still renders; image None when
        there is no reference or it failed."""
        ref = batch.record.reference
        if ref is None:
            return True, None
        if ref.kind == "own_scene":
            return True, None   # each submission's job is its own reference (_grade_own)
        if batch.id in self._references:
            return True, self._references[batch.id]
        if ref.kind == "file":
            self._references[batch.id] = np.load(ref.path)
            return True, self._references[batch.id]
        try:
            job = self.jobs.get(ref.job_id)
        except JobNotFound:
            self._references[batch.id] = None
            return True, None
        if job.status not in FINISHED:
            return False, None
        image = self.jobs.film_image(ref.job_id) if job.status == JobStatus.done else None
        self._references[batch.id] = None if image is None else grading.check_reference(image)
        return True, self._references[batch.id]

    def _update(self, batch: Batch) -> None:
        with batch.lock:
            rec = batch.record
            changed = False
            ready, ref_image = self._reference_image(batch)
            for row in list(rec.rows):
                if row.job_id is None or row.student in rec.written:
                    continue
                try:
                    job = self.jobs.get(row.job_id)
                except JobNotFound:
                    self._write_row(batch, row.model_copy(update={
                        "status": "failed", "errors": [f"job: {row.job_id} was deleted"]}), None, None)
                    changed = True
                    continue
                live = self._row_from_job(row, job)
                if job.status in FINISHED and ready:
                    image = self.jobs.film_image(job.id)
                    grade = None
                    if rec.reference is not None and rec.reference.kind == "own_scene":
                        image, grade, note = self._grade_own(batch, row.student, job,
                                                             image)
                        if note:
                            live = live.model_copy(update={"notes": live.notes + [note]})
                        if grade is not None and grade.bias is not None:
                            live = live.model_copy(update={
                                "bias_unbiased": grade.bias.unbiased,
                                "bias_summary": grade.bias.summary()})
                    elif ref_image is not None and image is not None and job.status == JobStatus.done:
                        grade = grading.grade(image, ref_image)
                    elif rec.reference is not None and job.status == JobStatus.done:
                        live = live.model_copy(update={"notes": live.notes + [
                            "not graded: the reference image is not available"]})
                    reference = ref_image
                    if rec.reference is not None and rec.reference.kind == "own_scene":
                        reference = self.jobs.film_image(job.id)
                    self._write_row(batch, live, image, job.scene.model_dump(mode="json"), grade,
                                    reference)
                    changed = True
                elif live != row:
                    batch.replace_row(live)
                    changed = True
            if all(r.student in rec.written for r in rec.rows):
                # The report (and its checksums) on disk before the batch reads `done`: a
                # service killed in between finds a done batch with its report.
                self._write_report(batch)
                rec.status = "canceled" if rec.canceled else "done"
                rec.finished_at = time.time()
                self._changed(batch)
                batch.report_version = batch.version
            elif changed:
                if rec.status == "queued":
                    rec.status = "running"
                self._changed(batch)

    def _grade_own(self, batch: Batch, student: str, job, reference):
        """A student's own render against its scene's reference (the job's film): (the image to
        show, the grade with its bias test, a note). The image shown is the student's."""
        path = student_image(self._scene_dir(batch, student))
        if path is None:
            return None, None, "not graded: the student's render is missing"
        try:
            image = grading.load_reference(path)
        except (grading.ReferenceImageError, OSError, ValueError) as err:
            return None, None, f"not graded: {err}".replace("reference: ", "render: ", 1)
        variance = self.jobs.film_variance(job.id)
        if reference is None or variance is None or job.status != JobStatus.done:
            return image, None, "not graded: the reference of the scene did not finish"
        grade = grading.grade(image, reference)
        if image.shape != reference.shape:
            return image, grade, (f"bias not tested: the render is {image.shape[1]}x"
                                  f"{image.shape[0]}, its scene {reference.shape[1]}x"
                                  f"{reference.shape[0]}")
        var, independent = variance
        block = BIAS_BLOCK_PX * BIAS_BLOCK_PX
        spp = job.scene.render.spp
        dof = block * max(spp - 1, 1) if independent else block
        result = bias_test(image, reference, var, reference_dof=dof)
        return image, replace(grade, bias=result), None

    @staticmethod
    def _row_from_job(row: SubmissionRow, job) -> SubmissionRow:
        v = job_view(job)
        last = next((p.relmse for p in reversed(v.convergence) if p.relmse is not None), None)
        status, stop = _plain(v.status), _plain(v.stop_reason)
        return row.model_copy(update={
            "status": status if status in report.STATUSES else row.status, "stop_reason": stop,
            "errors": [v.error] if v.error else [], "warnings": v.warnings,
            "spp": v.progress.spp_done, "seconds": v.elapsed_s, "samples_per_s": v.samples_per_s,
            "invalid_samples": v.invalid_samples, "relmse_estimate": last})

    def _persist(self, batch: Batch) -> None:
        self.store.save_batch(batch.id, batch.record.created_at, batch.record.model_dump_json())

    def _changed(self, batch: Batch) -> None:
        self._persist(batch)
        batch.version += 1

    # --- restart -----------------------------------------------------------------------------------------
    def _restore(self, data: str) -> None:
        """Bring back a persisted batch: its jobs resumed with the job manager; a valid
        submission whose job was never created (the service stopped in between) gets it now,
        under the id it was given."""
        try:
            record = BatchRecord.model_validate_json(data)
        except Exception:
            return  # unreadable record: nothing to resume (its files stay on disk)
        batch = Batch(record)
        self._batches[record.id] = batch
        self._check_files(batch)
        if record.status in ("done", "canceled"):
            return
        for row in record.rows:
            if row.job_id is None or row.student in record.written:
                continue
            try:
                self.jobs.get(row.job_id)
            except JobNotFound:
                prep = prepare(self._stored_submission(batch, row.student), record.options,
                               self.settings)
                if prep.errors:
                    batch.replace_row(row.model_copy(update={"status": "invalid",
                                                             "errors": prep.errors, "job_id": None}))
                else:
                    self._submit_job(batch, row.student, prep, row.job_id)
        self._write_invalid_rows(batch)
