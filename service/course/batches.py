"""Batches: a course's submissions rendered as jobs of the one pool, with a report per student.

A batch is a layer above jobs (DESIGN.md): it creates, watches and cancels jobs through the
JobManager's public methods and never reaches into them. A submission that fails validation never
becomes a job; it is a row with its errors. Every valid submission is one job, so batches share
the pool, its fairness and its fault handling with every other job, and a restarted service
resumes their jobs like any other.

The concerns live in their own modules; this one creates, controls and restores batches:
- batch_records: the options, the persisted record, seeds and job ids;
- batch_prepare: one submission validated and made ready to render (budget, seed);
- batch_reference: the reference image (a file, a job, each submission's own scene);
- batch_watch: the thread that follows the jobs and writes each student's files;
- batch_outputs: the output files, the report, the results zip, checksums for restarts;
- regrade: scoring a finished batch again without rendering.
"""
from __future__ import annotations

import shutil
import threading
import time
import uuid
from pathlib import Path

from service.config import Settings
from service.course import report
from service.course.assignment import Assignment
from service.course.batch_outputs import THUMBNAIL_PX, BatchOutputs, options_view, thumbnail
from service.course.batch_prepare import (STUDENT_IMAGE_NAMES, Prepared, capped_size, prepare,
                                          student_image)
from service.course.batch_records import (DEFAULT_BATCH_PRIORITY, Batch, BatchNotFound,
                                          BatchOptions, BatchRecord, BatchStatus, Reference,
                                          job_id as job_id_of, submission_seed,
                                          submission_share)
from service.course.batch_reference import References
from service.course.batch_watch import WATCH_INTERVAL_S, BatchWatcher
from service.course.report import SubmissionRow
from service.course.submissions import (BatchInputError, Submission, read_submissions,
                                        write_json_submissions)
from service.jobs.manager import JobConflict, JobManager, JobNotFound
from service.jobs.store import Store
from service.jobs.views import job_view

__all__ = ["BatchManager", "BatchOptions", "BatchRecord", "BatchStatus", "Batch", "BatchNotFound",
           "BatchInputError", "Reference", "Prepared", "prepare", "student_image",
           "submission_seed", "submission_share", "thumbnail", "capped_size", "options_view", "WATCH_INTERVAL_S",
           "THUMBNAIL_PX", "STUDENT_IMAGE_NAMES", "DEFAULT_BATCH_PRIORITY"]


class BatchManager:
    """Batches over one JobManager. The CLI runs one in-process; the service holds one."""

    def __init__(self, settings: Settings, jobs: JobManager, store: Store):
        self.settings = settings
        self.jobs = jobs
        self.store = store
        self._batches: dict[str, Batch] = {}
        self._lock = threading.Lock()
        self.outputs = BatchOutputs(store)
        self.references = References(settings, jobs)
        self._watcher = BatchWatcher(self)
        for data in store.load_batches():
            self._restore(data)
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
                subs = write_json_submissions(scenes, input_dir, self.settings)
            else:
                subs = read_submissions(Path(source), input_dir, self.settings)
            reference = self.references.set_up(batch_id, root, options, reference_file, reference_scene,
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
            job_id = job_id_of(batch_id, sub.student, 0)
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
            self.outputs.write_invalid_rows(batch)
        return batch

    def _submit_job(self, batch: Batch, student: str, prep: Prepared, job_id: str) -> None:
        o = batch.record.options
        # The time limit is each submission's budget of its own core-seconds (the CPU time of
        # its tiles), not wall time: what classmates submitted does not change it. Each
        # submission is a fair-share group of its own, so a heavy one cannot starve the rest.
        self.jobs.create(prep.scene, f"{batch.record.name}: {student}", o.priority, o.tile_size,
                         None, o.target_error, prep.warnings, owner=batch.record.owner,
                         job_id=job_id, scene_dir=str(self.scene_dir(batch, student)),
                         core_seconds_limit=o.time_limit_s,
                         share=submission_share(batch.record.owner, batch.id, student))

    def scene_dir(self, batch: Batch, student: str) -> Path:
        return Path(batch.record.input_dir) / report.student_dirname(student)

    def _stored_submission(self, batch: Batch, student: str,
                           errors: list[str] | None = None) -> Submission:
        """A submission read again from the batch's copy of its files (rerun, restart). Without
        exactly one scene file it carries errors (prepare's own "no scene file" when None)."""
        folder = self.scene_dir(batch, student)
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
            self.outputs.changed(batch)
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
                self.outputs.write_row(batch, batch.row(student), None, None)
            else:
                job_id = job_id_of(batch.id, student, n)
                batch.replace_row(SubmissionRow(student=student, status="queued", job_id=job_id,
                                                notes=prep.notes, warnings=prep.warnings,
                                                width=prep.scene.render.width,
                                                height=prep.scene.render.height,
                                                features=prep.features,
                                                student_image=prep.student_image is not None))
                self.outputs.persist(batch)
                self._submit_job(batch, student, prep, job_id)
            self.outputs.changed(batch)
        return batch

    def shutdown(self, timeout_s: float | None = None) -> None:
        """Stop watching within timeout_s (settings.stop_deadline_s): what was written stays."""
        self._watcher.stop(self.settings.stop_deadline_s if timeout_s is None else timeout_s)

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
        """The batch's output folder with its report files up to date (BatchOutputs)."""
        return self.outputs.report_files(self.get(batch_id))

    def report_file(self, batch_id: str, name: str) -> bytes:
        return self.outputs.report_file(self.get(batch_id), name)

    def results_zip(self, batch_id: str) -> Path:
        return self.outputs.results_zip(self.get(batch_id))

    @staticmethod
    def options_view(batch: Batch) -> dict:
        return options_view(batch)

    def regrade(self, batch_id: str, assignment: Assignment) -> list:
        """Score a finished batch again under another assignment (tests, points, thresholds),
        rendering nothing; returns whose score moved (service.course.regrade.Moved)."""
        from service.course import regrade
        return regrade.regrade_batch(self.get(batch_id), assignment, self.outputs)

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
        self.outputs.check_files(batch)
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
        self.outputs.write_invalid_rows(batch)