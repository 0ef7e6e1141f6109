"""A batch's report files: one row per submission, Gradescope's results.json, the CSV and JSON
report, the contact sheet and the HTML page (the two last in contact_sheet.py, report_html.py).

Everything here is a pure function of rows, images and dicts: the batch machinery decides what
the rows say, this module only writes them down. Student ids and errors are hostile input
(any Unicode, `..`, `<script>`, `=cmd|...`): folder names, CSV cells and HTML are escaped.
"""
from __future__ import annotations

import csv
import hashlib
import json
import math
import unicodedata
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Literal

import numpy as np
from pydantic import BaseModel, field_validator

from service.config import MAX_DIRNAME_BYTES
from service.course.grading import Grade
from tracer import write_bytes_durably, write_durably, write_image

if TYPE_CHECKING:
    from service.course.assignment import Assignment

#: Every status a row can have, finished ones first (the order of counts and of the page's tally).
STATUSES = ("done", "invalid", "failed", "canceled", "queued", "running")
FINISHED_STATUSES = ("done", "invalid", "failed", "canceled")


class SubmissionRow(BaseModel):
    """One submission's line of the report (the batch contract)."""
    student: str
    status: Literal["queued", "running", "done", "invalid", "failed", "canceled"]
    stop_reason: str | None = None          # spp | target_error | time_limit | core_budget | canceled | failed
    errors: list[str] = []                  # "field: rule", exactly as /jobs reports them
    warnings: list[str] = []
    notes: list[str] = []                   # e.g. "size capped from 1024x768 to 256x192 ..."
    job_id: str | None = None
    width: int | None = None
    height: int | None = None
    spp: int | None = None                  # samples per pixel done
    seconds: float | None = None            # render time of its job
    core_seconds: float | None = None       # CPU time of its own tiles, summed over cores
    budget_core_s: float | None = None      # its budget of core-seconds (the batch's time limit)
    at_budget: bool | None = None           # stopped because its core-seconds reached the budget
    samples_per_s: float | None = None
    invalid_samples: int | None = None
    relmse_estimate: float | None = None    # the film's own estimate
    relmse_ref: float | None = None         # with a reference only
    flip: float | None = None
    psnr: float | None = None
    score: float | None = None              # Gradescope score: the sum of the tests' scores
    max_score: float | None = None          # the assignment's points
    tests: list[dict] = []                  # every test: name, score, max_score, status, visibility, output
    features: dict[str, int] | None = None  # assignment.scene_features of the scene as rendered
    student_image: bool = False             # the submission handed in its own render
    bias_unbiased: bool | None = None       # bias.bias_test's verdict on the student's render
    bias_summary: str | None = None
    integrity: list[str] = []               # integrity.find's hints: copies, near copies (never a verdict)

    @field_validator("seconds", "core_seconds", "samples_per_s", "relmse_estimate", "relmse_ref", "flip", "psnr",
                     "score")
    @classmethod
    def _finite_or_none(cls, value: float | None) -> float | None:
        # JSON has no NaN or infinity: a figure that is not a number is no figure.
        return value if value is None or math.isfinite(value) else None


#: report.csv's columns, in order. The reference columns are always there (empty without a
#: reference) so that a course's scripts read every batch's CSV the same way.
CSV_COLUMNS = ("student", "status", "stop_reason", "errors", "warnings", "width", "height", "spp",
               "seconds", "samples_per_s", "invalid_samples", "relmse_estimate",
               "relmse_ref", "flip", "psnr", "score", "notes", "job_id", "max_score", "tests",
               "integrity", "core_seconds", "budget_core_s", "at_budget")
#: Lists in a CSV cell are joined with this.
CSV_LIST_SEPARATOR = " | "
_TEXT_COLUMNS = {"student", "status", "stop_reason", "errors", "warnings", "notes", "job_id", "tests",
                 "integrity"}
#: A spreadsheet runs a cell that starts with one of these as a formula (OWASP "CSV injection");
#: the apostrophe is in the set so that guard_cell stays reversible.
_FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r", "'")


# --- Scores (Gradescope's results.json) ----------------------------------------------------------

TEST_VALID = "scene is valid"
TEST_CLEAN = "renders without invalid samples"
TEST_REFERENCE = "matches the reference"


def _lines(title: str, items: Iterable[str]) -> str:
    items = list(items)
    return title + "".join(f"\n  {item}" for item in items)


def assignment_of(assignment: "Assignment | None", *, with_reference: bool,
                  pass_flip: float | None) -> "Assignment":
    """The assignment a batch grades by: its own, or the shorthand of the flags."""
    from service.course.assignment import shorthand
    return assignment or shorthand(with_reference=with_reference, pass_flip=pass_flip)


def results_json(row: SubmissionRow, *, with_reference: bool, pass_flip: float | None,
                 assignment: "Assignment | None" = None) -> dict:
    """The submission's results.json in Gradescope's autograder format (formats/gradescope.py):
    the assignment's tests (or the flags' shorthand: "scene is valid", "renders without invalid
    samples", and with a reference "matches the reference")."""
    from service.course.formats.gradescope import results
    return results(row, assignment_of(assignment, with_reference=with_reference,
                                      pass_flip=pass_flip))


def score(row: SubmissionRow, *, with_reference: bool, pass_flip: float | None,
          assignment: "Assignment | None" = None) -> SubmissionRow:
    """The row with its tests, score and max_score set (the same as its results.json)."""
    from service.course.scoring import grade_tests
    a = assignment_of(assignment, with_reference=with_reference, pass_flip=pass_flip)
    tests = grade_tests(a, row)
    return row.model_copy(update={"tests": tests, "score": round(sum(t["score"] for t in tests), 6),
                                  "max_score": a.max_score})


def apply_grade(row: SubmissionRow, grade: Grade | None) -> SubmissionRow:
    """The row with a grade's figures (and its note, if any) filled in."""
    if grade is None:
        return row
    notes = row.notes + ([grade.note] if grade.note else [])
    return row.model_copy(update={"relmse_ref": grade.relmse, "flip": grade.flip,
                                  "psnr": grade.psnr, "notes": notes})


def summary(row: SubmissionRow) -> str:
    """One paragraph about the submission, for results.json's output and the HTML page."""
    if row.status == "invalid":
        text = f"The scene is invalid ({_count(row.errors, 'error')}); it was not rendered."
    elif row.status == "done":
        size = f"{row.width}x{row.height}" if row.width and row.height else "?"
        stop = {"target_error": " (stopped at the target error)",
                "time_limit": " (stopped at the time limit)",
                "core_budget": f" (stopped at its budget of {_fmt(row.budget_core_s)} "
                               "core-seconds)"}.get(row.stop_reason or "", "")
        cost = f", {_fmt(row.core_seconds)} core-seconds" if row.core_seconds is not None else ""
        text = f"Rendered {size} at {row.spp} spp in {_fmt(row.seconds)} s{cost}{stop}."
    elif row.status == "failed":
        text = "The render failed."
    elif row.status == "canceled":
        text = "The render was canceled."
    else:
        text = f"The submission is {row.status}."
    return " ".join([text] + row.notes)


def _count(items: list, noun: str) -> str:
    return f"{len(items)} {noun}{'' if len(items) == 1 else 's'}"


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.4g}"


# --- Files of one submission ---------------------------------------------------------------------

_UNSAFE_IN_NAMES = set('/\\:*?"<>|%')
_WINDOWS_DEVICES = {"CON", "PRN", "AUX", "NUL", *(f"COM{i}" for i in range(10)),
                    *(f"LPT{i}" for i in range(10))}


def _escape(ch: str) -> str:
    return "".join(f"%{b:02X}" for b in ch.encode("utf-8", "surrogatepass"))


def student_dirname(student: str) -> str:
    """A folder name for a student id: one path component, the same on Linux, macOS and Windows,
    distinct for distinct ids. Unsafe characters (separators, controls, a leading dot, trailing
    dots or spaces, Windows' reserved names) become %XX of their UTF-8 bytes, as '%' itself does;
    an id too long for a file name is cut and ends with "%~" and a hash of the whole id."""
    if student == "":
        return "%"   # cannot come from escaping: '%' is always followed by two hex digits there
    out = []
    for i, ch in enumerate(student):
        unsafe = (ch in _UNSAFE_IN_NAMES or unicodedata.category(ch)[0] == "C"
                  or (i == 0 and ch == ".") or (i == len(student) - 1 and ch in ". "))
        out.append(_escape(ch) if unsafe else ch)
    if student.split(".")[0].upper() in _WINDOWS_DEVICES:
        out[0] = _escape(student[0])
    name = "".join(out)
    if len(name.encode("utf-8")) > MAX_DIRNAME_BYTES:
        digest = hashlib.sha256(student.encode("utf-8", "surrogatepass")).hexdigest()[:16]
        keep = name.encode("utf-8")[:MAX_DIRNAME_BYTES - 18].decode("utf-8", "ignore")
        name = f"{keep}%~{digest}"
    return name


def _write_text(path: Path, text: str) -> None:
    # A lone surrogate (an undecodable zip name) is written as its \\udcXX escape, not a crash.
    # Every output file is written atomically and durably (tracer.durable): a crash leaves the
    # old file or the new one; the batch keeps each one's checksum (BatchRecord.files).
    write_bytes_durably(path, text.encode("utf-8", errors="backslashreplace"))


def _json(data: Any) -> str:
    return json.dumps(data, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


#: Every file write_submission may write into a student's folder.
SUBMISSION_FILES = ("image.png", "image.exr", "scene.json", "flip.png", "bias.png", "results.json",
                    "prairielearn.json")


def write_submission(directory: str | Path, row: SubmissionRow, image: np.ndarray | None,
                     scene: dict | None, grade: Grade | None, *,
                     with_reference: bool | None = None, pass_flip: float | None = None,
                     assignment: "Assignment | None" = None,
                     reference: np.ndarray | None = None) -> list[Path]:
    """Write one submission's files into directory (created): image.png (display), image.exr
    (linear), scene.json (the scene as rendered), flip.png (with a grade) and results.json
    (always). Only what exists: an invalid submission gets results.json alone, and files of an
    earlier run in directory that this one does not write are removed (a rerun that turned
    invalid leaves no old image behind). with_reference defaults to "a grade is given".
    Returns the paths written."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for name in SUBMISSION_FILES:
        (directory / name).unlink(missing_ok=True)
    written = []
    if image is not None:
        for name in ("image.png", "image.exr"):
            write_durably(directory / name, lambda tmp: write_image(tmp, image))
            written.append(directory / name)
    if scene is not None:
        _write_text(directory / "scene.json", _json(scene))
        written.append(directory / "scene.json")
    if grade is not None:
        from PIL import Image  # the error map is display-referred already: no sRGB transfer
        picture = Image.fromarray(np.ascontiguousarray(grade.flip_map, dtype=np.uint8), "RGB")
        write_durably(directory / "flip.png", lambda tmp: picture.save(tmp, format="PNG"))
        written.append(directory / "flip.png")
        if grade.bias is not None:
            bias_picture = Image.fromarray(grade.bias.bias_map, "RGB")
            write_durably(directory / "bias.png", lambda tmp: bias_picture.save(tmp, format="PNG"))
            written.append(directory / "bias.png")
    results = results_json(row, with_reference=grade is not None if with_reference is None
                           else with_reference, pass_flip=pass_flip, assignment=assignment)
    _write_text(directory / "results.json", _json(results))
    written.append(directory / "results.json")
    from service.course.formats import prairielearn
    from tracer import to_display
    images = {}
    if image is not None:
        images["render"] = to_display(np.asarray(image, np.float32))
    if reference is not None:
        images["reference"] = to_display(np.asarray(reference, np.float32))
    if grade is not None:
        images["bias map" if grade.bias is not None else "FLIP error map"] = (
            grade.bias.bias_map if grade.bias is not None else grade.flip_map)
    a = assignment_of(assignment, with_reference=grade is not None if with_reference is None
                      else with_reference, pass_flip=pass_flip)
    _write_text(directory / "prairielearn.json", _json(prairielearn.results(row, a, images)))
    written.append(directory / "prairielearn.json")
    return written


# --- The batch's report --------------------------------------------------------------------------

def counts(rows: Iterable[SubmissionRow]) -> dict[str, int]:
    result = dict.fromkeys(STATUSES, 0)
    for row in rows:
        result[row.status] += 1
    return result


def guard_cell(text: str) -> str:
    """A CSV text cell a spreadsheet shows as text, never runs: a leading = + - @ tab CR (or ')
    gets an apostrophe in front (unguard_cell takes it off)."""
    return "'" + text if text.startswith(_FORMULA_STARTS) else text


def unguard_cell(text: str) -> str:
    return text[1:] if text.startswith("'") else text


def csv_record(row: SubmissionRow) -> list[str]:
    data = row.model_dump()
    record = []
    for column in CSV_COLUMNS:
        value = data[column]
        if column == "tests":
            value = [f"{t['name']}: {t['score']:g}/{t['max_score']:g}" for t in value]
        if isinstance(value, list):
            value = CSV_LIST_SEPARATOR.join(value)
        text = "" if value is None else str(value)
        record.append(guard_cell(text) if column in _TEXT_COLUMNS else text)
    return record


def write_csv(path: str | Path, rows: Iterable[SubmissionRow]) -> None:
    """report.csv: UTF-8 with a byte-order mark (so that Excel reads Unicode ids right),
    RFC 4180 quoting, one line per submission."""
    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8-sig", errors="backslashreplace", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(CSV_COLUMNS)
            writer.writerows(csv_record(row) for row in rows)

    write_durably(path, write)


def read_csv(path: str | Path) -> list[dict[str, str]]:
    """report.csv back as dicts of text, the formula guard taken off (for scripts and tests)."""
    with open(path, encoding="utf-8-sig", newline="") as f:
        return [{k: unguard_cell(v) if k in _TEXT_COLUMNS else v for k, v in record.items()}
                for record in csv.DictReader(f)]


def report_data(rows: list[SubmissionRow], *, title: str, options: dict) -> dict:
    """report.json's content: the title, the batch's options, the counts per status and the rows
    (the same fields as report.csv, lists as lists)."""
    return {"title": title, "options": options, "counts": counts(rows), "columns": list(CSV_COLUMNS),
            "submissions": [row.model_dump() for row in rows]}


def write_report(out_dir: str | Path, rows: list[SubmissionRow],
                 thumbnails: dict[str, np.ndarray | None], *, title: str, options: dict,
                 max_score: float | None = None) -> list[Path]:
    """Write report.csv, report.json, contact_sheet.png and index.html into out_dir.

    thumbnails maps a student id to its image (H x W x 3: linear float, or uint8 display) or
    None; a row without one gets a labelled placeholder. The FLIP maps that write_submission
    left in out_dir/<student_dirname>/flip.png go into index.html beside the FLIP figures.
    Returns the paths written."""
    from PIL import Image

    from service.course.contact_sheet import contact_sheet
    from service.course.report_html import report_html

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / name for name in ("report.csv", "report.json", "contact_sheet.png",
                                         "index.html")]
    flip_maps, bias_maps = {}, {}
    for row in rows:
        flip_png = out_dir / student_dirname(row.student) / "flip.png"
        if row.flip is not None and flip_png.is_file():
            with Image.open(flip_png) as picture:
                flip_maps[row.student] = np.asarray(picture.convert("RGB"))
        bias_png = out_dir / student_dirname(row.student) / "bias.png"
        if row.bias_unbiased is not None and bias_png.is_file():
            with Image.open(bias_png) as picture:
                bias_maps[row.student] = np.asarray(picture.convert("RGB"))
    write_csv(paths[0], rows)
    _write_text(paths[1], _json(report_data(rows, title=title, options=options)))
    sheet = contact_sheet(rows, thumbnails, title=title)
    write_durably(paths[2], lambda tmp: sheet.save(tmp, format="PNG"))
    from service.course.formats import canvas
    canvas.write_csv(out_dir / "canvas.csv", rows, assignment_name=title,
                     max_score=max_score if max_score is not None else
                     max((r.max_score or 0.0 for r in rows), default=0.0))
    paths.append(out_dir / "canvas.csv")
    _write_text(paths[3], report_html(rows, thumbnails, title=title, options=options,
                                      flip_maps=flip_maps, bias_maps=bias_maps))
    return paths
