"""The batch watcher: one thread that follows every unfinished batch's jobs, writes each
student's files once its job has finished (graded against the reference, or, for own-scene
assignments, the student's render tested for bias against its scene's reference), and the report
once every row is final.
"""
from __future__ import annotations

import threading
import time
from dataclasses import replace

from service.config import BIAS_BLOCK_PX
from service.course import grading, report
from service.course.batch_prepare import student_image
from service.course.batch_records import Batch
from service.course.bias import bias_test
from service.course.report import SubmissionRow
from service.jobs.manager import FINISHED, JobNotFound, JobStatus
from service.jobs.views import job_view

#: How often the watcher looks at a batch's jobs.
WATCH_INTERVAL_S = 0.25


def _plain(value):
    """An enum's value (the job record's statuses are enums; a report row holds words)."""
    return getattr(value, "value", value)


class BatchWatcher:
    """Follows the batches of one BatchManager (its jobs, outputs and references)."""

    def __init__(self, manager):
        self.manager = manager
        self.outputs = manager.outputs
        self.references = manager.references
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self.run, name="batch-watcher", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float) -> None:
        self._stopping.set()
        self._thread.join(timeout=timeout_s)

    def run(self) -> None:
        """The watcher thread's body: every unfinished batch looked at each WATCH_INTERVAL_S."""
        while not self._stopping.wait(WATCH_INTERVAL_S):
            for batch in self.manager.list():
                if batch.record.status in ("done", "canceled"):
                    continue
                try:
                    self.update(batch)
                except Exception as err:  # one broken batch must not stop the others
                    with batch.lock:
                        batch.record.status = "canceled"
                        batch.record.finished_at = time.time()
                        for r in batch.record.rows:
                            if r.student not in batch.record.written:
                                r.errors.append(f"batch: {type(err).__name__}: {err}")
                        self.outputs.changed(batch)

    def update(self, batch: Batch) -> None:
        with batch.lock:
            rec = batch.record
            changed = False
            ready, ref_image = self.references.image(batch)
            for row in list(rec.rows):
                if row.job_id is None or row.student in rec.written:
                    continue
                try:
                    job = self.manager.jobs.get(row.job_id)
                except JobNotFound:
                    self.outputs.write_row(batch, row.model_copy(update={
                        "status": "failed", "errors": [f"job: {row.job_id} was deleted"]}), None, None)
                    changed = True
                    continue
                live = self._row_from_job(row, job)
                if job.status in FINISHED and ready:
                    image = self.manager.jobs.film_image(job.id)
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
                        reference = self.manager.jobs.film_image(job.id)
                    self.outputs.write_row(batch, live, image, job.scene.model_dump(mode="json"), grade,
                                    reference)
                    changed = True
                elif live != row:
                    batch.replace_row(live)
                    changed = True
            if all(r.student in rec.written for r in rec.rows):
                # The report (and its checksums) on disk before the batch reads `done`: a
                # service killed in between finds a done batch with its report.
                self.outputs.write_report(batch)
                rec.status = "canceled" if rec.canceled else "done"
                rec.finished_at = time.time()
                self.outputs.changed(batch)
                batch.report_version = batch.version
            elif changed:
                if rec.status == "queued":
                    rec.status = "running"
                self.outputs.changed(batch)

    def _grade_own(self, batch: Batch, student: str, job, reference):
        """A student's own render against its scene's reference (the job's film): (the image to
        show, the grade with its bias test, a note). The image shown is the student's."""
        path = student_image(self.manager.scene_dir(batch, student))
        if path is None:
            return None, None, "not graded: the student's render is missing"
        try:
            image = grading.load_reference(path)
        except (grading.ReferenceImageError, OSError, ValueError) as err:
            return None, None, f"not graded: {err}".replace("reference: ", "render: ", 1)
        variance = self.manager.jobs.film_variance(job.id)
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
            "core_seconds": v.core_seconds, "budget_core_s": v.core_seconds_limit,
            "at_budget": None if v.core_seconds_limit is None else stop == "core_budget",
            "invalid_samples": v.invalid_samples, "relmse_estimate": last})

