"""A batch's output files: each student's folder, the report (CSV, JSON, contact sheet,
index.html, integrity hints), the results zip, and the checksums that let a restart find and
write again a damaged or missing file.

BatchOutputs writes; it never renders nor watches jobs. It persists the batch record after
writing (the checksums are part of it), through the store the manager gave it.
"""
from __future__ import annotations

import json
import logging
import zipfile
from pathlib import Path

import numpy as np

from tracer import check_file, sha256_file

from service.course import report
from service.course.batch_records import Batch
from service.course.report import SubmissionRow
from service.jobs.store import Store

log = logging.getLogger("paintfarm")

#: Thumbnails kept in memory for the contact sheet are at most this many pixels wide or high.
THUMBNAIL_PX = 128


def thumbnail(image: np.ndarray) -> np.ndarray:
    """A box-filtered copy at most THUMBNAIL_PX on a side (linear radiance)."""
    h, w = image.shape[:2]
    step = max(1, -(-max(h, w) // THUMBNAIL_PX))
    hh, ww = h // step * step or h, w // step * step or w
    if step == 1 or hh < step or ww < step:
        return image.copy()
    return image[:hh, :ww].reshape(hh // step, step, ww // step, step, 3).mean(axis=(1, 3))


class BatchOutputs:
    """The files of every batch in one store."""

    def __init__(self, store: Store):
        self.store = store

    # --- the record -------------------------------------------------------------------------------
    def persist(self, batch: Batch) -> None:
        self.store.save_batch(batch.id, batch.record.created_at, batch.record.model_dump_json())

    def changed(self, batch: Batch) -> None:
        self.persist(batch)
        batch.version += 1

    # --- the report ---------------------------------------------------------------------------------
    def report_files(self, batch: Batch) -> Path:
        """The batch's output folder with report.csv, report.json, contact_sheet.png and
        index.html up to date."""
        with batch.lock:
            if batch.report_version != batch.version:
                self.write_report(batch)
            return Path(batch.record.out_dir)

    def report_file(self, batch: Batch, name: str) -> bytes:
        """One report file's current bytes, read under the batch's lock: a request that streamed
        the file from disk could meet another request rewriting it."""
        with batch.lock:
            return (self.report_files(batch) / name).read_bytes()

    def results_zip(self, batch: Batch) -> Path:
        """Every output file of the batch in one zip (rebuilt when the batch changed)."""
        out = self.report_files(batch)
        target = self.store.batch_dir(batch.id) / "results.zip"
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

    def write_report(self, batch: Batch) -> None:
        rec = batch.record
        self._ensure_thumbnails(batch)
        self._integrity(batch)
        written = report.write_report(rec.out_dir, rec.rows, batch.thumbs, title=rec.name,
                                      options=options_view(batch),
                                      max_score=report.assignment_of(
                                          rec.options.assignment, with_reference=rec.reference is not None,
                                          pass_flip=rec.options.pass_flip).max_score)
        self.keep_checksums(batch, written)
        batch.report_version = batch.version
        self.persist(batch)

    @staticmethod
    def keep_checksums(batch: Batch, paths: list[Path]) -> None:
        out = Path(batch.record.out_dir)
        for path in paths:
            batch.record.files[path.relative_to(out).as_posix()] = sha256_file(path)

    def check_files(self, batch: Batch) -> None:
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
                    self.write_row(batch, row, None, None)
                elif rec.status == "done":
                    rec.status = "running"  # the watcher writes it once its job has an image
        if bad_report and rec.status in ("done", "canceled"):
            self.write_report(batch)
        if bad_students or bad_report:
            self.persist(batch)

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

    # --- one student's folder ---------------------------------------------------------------------
    def write_row(self, batch: Batch, row: SubmissionRow, image, scene: dict | None,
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
        self.keep_checksums(batch, written)
        batch.replace_row(row)
        batch.thumbs[row.student] = thumbnail(image) if image is not None else None
        if row.student not in rec.written:
            rec.written.append(row.student)

    def write_invalid_rows(self, batch: Batch) -> None:
        with batch.lock:
            for row in batch.record.rows:
                if row.status == "invalid" and row.student not in batch.record.written:
                    self.write_row(batch, row, None, None)
            self.changed(batch)


def options_view(batch: Batch) -> dict:
    """The batch's options as the report and the API show them."""
    o = batch.record.options.model_dump()
    o["reference"] = batch.record.reference is not None
    return o
