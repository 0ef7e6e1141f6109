"""Regrades without rendering: a finished batch's rows scored again under a new assignment (tests,
points, thresholds) and, optionally, against a new reference image, with a table of whose score
moved and by how much.

Scoring is a pure function of a row (service/course/scoring.py), so new tests or thresholds need
only the rows in report.json; a new reference needs each student's image.exr too (it is graded
again: relMSE, FLIP, PSNR). Nothing is rendered. Files of a submission whose row did not change
are rewritten with the same bytes (the same row and assignment give the same JSON), so a regrade
where nothing changed is bit-identical. A student's own render (own_scene) keeps its bias
verdict: the reference's variance is not kept in the output folder.
"""
from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from service.course import grading, report
from service.course.assignment import Assignment
from service.course.report import SubmissionRow


@dataclass(frozen=True)
class Moved:
    student: str
    old: float | None
    new: float | None

    @property
    def change(self) -> float:
        return (self.new or 0.0) - (self.old or 0.0)


MOVED_COLUMNS = ("student", "old_score", "new_score", "change")


def rescore(rows: list[SubmissionRow], assignment: Assignment, *,
            images: dict[str, np.ndarray] | None = None,
            reference: np.ndarray | None = None) -> tuple[list[SubmissionRow], list[Moved], dict]:
    """(new rows, whose score moved, the new grades by student when the reference changed)."""
    new_rows, moved, grades = [], [], {}
    for row in rows:
        updated = row
        if reference is not None and images and images.get(row.student) is not None \
                and not row.student_image:
            g = grading.grade(images[row.student], reference)
            grades[row.student] = g
            updated = row.model_copy(update={"relmse_ref": g.relmse, "flip": g.flip, "psnr": g.psnr})
        updated = report.score(updated, with_reference=True, pass_flip=None, assignment=assignment)
        if updated.score != row.score:
            moved.append(Moved(row.student, row.score, updated.score))
        new_rows.append(updated)
    return new_rows, moved, grades


def write_student_files(directory: Path, row: SubmissionRow, assignment: Assignment,
                        grade=None) -> None:
    """results.json and prairielearn.json of one submission (and flip.png for a new grade),
    leaving its images as they are."""
    from service.course.formats import gradescope, prairielearn
    from PIL import Image
    directory.mkdir(parents=True, exist_ok=True)
    report._write_text(directory / "results.json", report._json(gradescope.results(row, assignment)))
    if grade is not None:
        Image.fromarray(grade.flip_map, "RGB").save(directory / "flip.png")
    images = {}
    for label, name in (("render", "image.png"), ("FLIP error map", "flip.png"),
                        ("bias map", "bias.png")):
        if (directory / name).is_file():
            with Image.open(directory / name) as picture:
                images[label] = np.asarray(picture.convert("RGB"))
    report._write_text(directory / "prairielearn.json",
                       report._json(prairielearn.results(row, assignment, images)))


def write_moved(path: Path, moved: list[Moved]) -> None:
    with open(path, "w", encoding="utf-8", errors="backslashreplace", newline="") as f:
        w = csv.writer(f)
        w.writerow(MOVED_COLUMNS)
        for m in moved:
            w.writerow((report.guard_cell(m.student), "" if m.old is None else f"{m.old:.10g}",
                        "" if m.new is None else f"{m.new:.10g}", f"{m.change:+.10g}"))


def regrade_folder(out_dir: str | Path, assignment: Assignment,
                   reference: np.ndarray | None = None) -> list[Moved]:
    """Regrade a batch's output folder in place (what `paintfarm regrade` does); writes
    moved.csv beside report.csv and returns the same table."""
    from tracer import read_image
    out_dir = Path(out_dir)
    data = json.loads((out_dir / "report.json").read_text(encoding="utf-8"))
    rows = [SubmissionRow(**r) for r in data["submissions"]]
    images = {}
    for row in rows:
        exr = out_dir / report.student_dirname(row.student) / "image.exr"
        images[row.student] = read_image(exr) if exr.is_file() else None
    new_rows, moved, grades = rescore(rows, assignment, images=images, reference=reference)
    for old, row in zip(rows, new_rows):
        if row != old or row.student in grades:   # an unchanged row's files stay as they are
            write_student_files(out_dir / report.student_dirname(row.student), row, assignment,
                                grades.get(row.student))
    options = dict(data.get("options", {}))
    options["assignment"] = assignment.model_dump(mode="json")
    report.write_report(out_dir, new_rows, images, title=data.get("title", "batch"),
                        options=options, max_score=assignment.max_score)
    write_moved(out_dir / "moved.csv", moved)
    return moved


def regrade_batch(batch, assignment: Assignment, outputs) -> list[Moved]:
    """A finished batch (service.course.batch_records.Batch) scored again under another
    assignment, its changed files and report written through outputs (BatchOutputs)."""
    from service.jobs.manager import JobConflict
    with batch.lock:
        rec = batch.record
        if rec.status not in ("done", "canceled"):
            raise JobConflict(f"batch {rec.id} is still {rec.status}: regrade it once done")
        new_rows, moved, _ = rescore(rec.rows, assignment)
        for old, row in zip(rec.rows, new_rows):
            if row != old and row.student in rec.written:
                folder = report.student_dirname(row.student)
                write_student_files(Path(rec.out_dir) / folder, row, assignment)
                # The files changed on purpose: keep their new checksums (else the next start
                # would take them for damaged ones).
                outputs.keep_checksums(batch, [
                    Path(rec.out_dir) / name for name in rec.files
                    if name.startswith(folder + "/") and (Path(rec.out_dir) / name).is_file()])
        rec.rows = new_rows
        rec.options = rec.options.model_copy(update={"assignment": assignment})
        outputs.changed(batch)
        outputs.write_report(batch)
        write_moved(Path(rec.out_dir) / "moved.csv", moved)
    return moved
