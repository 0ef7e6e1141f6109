"""The batch report files: Gradescope results.json, CSV/JSON report, contact sheet, index.html,
and what hostile student ids and errors (formulas, markup, `..`, emoji, Arabic, very long) do."""
import csv
import json
from html.parser import HTMLParser

import numpy as np
import pydantic
import pytest
from PIL import Image, ImageFont

from service.course import contact_sheet as sheet_module
from service.config import SHEET_LABEL_PX, THUMB_PX
from service.course.contact_sheet import BACKGROUND, PLACEHOLDER, cell_origin, drawable_text, layout
from service.course.grading import grade
from service.jobs.manager import JobStatus
from service.course.report import (CSV_COLUMNS, SubmissionRow, apply_grade, read_csv, results_json,
                            score, student_dirname, write_csv, write_report, write_submission)
from service.course.report_html import report_html
from tracer import read_image, to_display

HOSTILE = ["=cmd|' /C calc'!A0", "<script>alert(1)</script>", "..", ".", "ali\"ce' onload=x",
           "😀🎨 emoji", "علي حسن", "x" * 300, "+SUM(A1)", "-2", "@me", "\tTab", "'quoted",
           "a/b\\c", "CON", "%41", "new\nline", "Ünïcødé Ελληνικά Кириллица 中文", ""]


def done_row(student="alice", **fields) -> SubmissionRow:
    values = dict(student=student, status="done", stop_reason="spp", width=32, height=24,
                  spp=64, seconds=1.25, samples_per_s=39321.6, invalid_samples=0,
                  relmse_estimate=0.02, job_id="j-1")
    return SubmissionRow(**{**values, **fields})


def invalid_row(student="mallory", errors=("objects[3].radius: must be > 0",
                                           "render.spp: must be <= 65536")) -> SubmissionRow:
    return SubmissionRow(student=student, status="invalid", errors=list(errors))


def failed_row(student="bob") -> SubmissionRow:
    return SubmissionRow(student=student, status="failed", stop_reason="failed",
                         errors=["tile (0, 0): worker died 3 times"], job_id="j-2")


def image(value=0.5, w=32, h=24) -> np.ndarray:
    return np.full((h, w, 3), value, np.float32)


# --- results.json --------------------------------------------------------------------------------

def check_gradescope(results: dict) -> None:
    """Gradescope's autograder results.json (gradescope/autograder_samples docs/specs.md): the
    keys it defines and nothing else (PrairieLearn's "gradable" is not one of them)."""
    assert set(results) <= {"score", "execution_time", "output", "output_format",
                            "test_output_format", "tests", "leaderboard"}
    assert "gradable" not in results
    assert results["output_format"] == "md" and results["test_output_format"] == "md"
    assert isinstance(results["score"], float) and isinstance(results["execution_time"], float)
    assert isinstance(results["output"], str)
    for test in results["tests"]:
        assert set(test) == {"name", "score", "max_score", "status", "visibility", "output"}
        assert test["visibility"] in ("visible", "hidden", "after_due_date", "after_published")
        assert isinstance(test["name"], str) and isinstance(test["output"], str)
        assert test["status"] in ("passed", "failed")
        assert 0 <= test["score"] <= test["max_score"]
    assert results["score"] == sum(t["score"] for t in results["tests"])
    json.dumps(results, allow_nan=False)


def by_name(results):
    return {t["name"]: t for t in results["tests"]}


def test_results_json_of_a_clean_render():
    results = results_json(done_row(), with_reference=False, pass_flip=None)
    check_gradescope(results)
    assert [t["name"] for t in results["tests"]] == ["scene is valid",
                                                     "renders without invalid samples"]
    assert results["score"] == 2.0
    assert results["execution_time"] == 1.25
    assert "Rendered 32x24 at 64 spp" in results["output"]


def test_results_json_with_a_reference_scores_the_flip_threshold():
    row = done_row(flip=0.05, relmse_ref=0.01, psnr=35.0)
    passing = results_json(row, with_reference=True, pass_flip=0.1)
    check_gradescope(passing)
    assert by_name(passing)["matches the reference"]["status"] == "passed"
    assert passing["score"] == 3.0
    failing = results_json(row.model_copy(update={"flip": 0.2}), with_reference=True, pass_flip=0.1)
    assert by_name(failing)["matches the reference"]["status"] == "failed"
    assert "above the threshold 0.1" in by_name(failing)["matches the reference"]["output"]
    assert failing["score"] == 2.0
    # No threshold: the figures are shown, the test counts for nothing.
    informative = results_json(row, with_reference=True, pass_flip=None)
    check_gradescope(informative)
    assert by_name(informative)["matches the reference"]["max_score"] == 0.0
    assert informative["score"] == 2.0


def test_results_json_of_an_invalid_submission_lists_every_error():
    row = invalid_row()
    results = results_json(row, with_reference=True, pass_flip=0.1)
    check_gradescope(results)
    assert results["score"] == 0.0
    valid = by_name(results)["scene is valid"]
    assert valid["status"] == "failed"
    for error in row.errors:
        assert error in valid["output"]
    assert all(t["status"] == "failed" for t in results["tests"])


def test_results_json_of_failed_and_dirty_renders():
    failed = results_json(failed_row(), with_reference=False, pass_flip=None)
    check_gradescope(failed)
    assert failed["score"] == 1.0   # the scene was valid
    assert "worker died" in by_name(failed)["renders without invalid samples"]["output"]
    dirty = results_json(done_row(invalid_samples=7), with_reference=False, pass_flip=None)
    assert by_name(dirty)["renders without invalid samples"]["status"] == "failed"
    assert "7 invalid samples" in by_name(dirty)["renders without invalid samples"]["output"]
    canceled = results_json(SubmissionRow(student="c", status="canceled"), with_reference=False,
                            pass_flip=None)
    check_gradescope(canceled)
    assert canceled["score"] == 1.0


def test_score_sets_the_rows_score_as_results_json_does():
    for row in (done_row(flip=0.01), done_row(invalid_samples=2), invalid_row(), failed_row()):
        scored = score(row, with_reference=True, pass_flip=0.1)
        assert scored.score == results_json(row, with_reference=True, pass_flip=0.1)["score"]
        assert row.score is None    # the original is left alone


def test_apply_grade_fills_the_reference_columns_and_the_note():
    ref = image(0.5, 64, 48)
    g = grade(image(0.6), ref)
    row = apply_grade(done_row(notes=["size capped"]), g)
    assert (row.relmse_ref, row.flip, row.psnr) == (g.relmse, g.flip, g.psnr)
    assert row.notes == ["size capped", g.note] and "resized" in g.note


def test_rows_refuse_unknown_statuses_and_drop_non_finite_figures():
    with pytest.raises(pydantic.ValidationError):
        SubmissionRow(student="a", status="exploded")
    assert SubmissionRow(student="a", status=JobStatus.done).status == "done"
    row = done_row(relmse_estimate=float("nan"), psnr=float("inf"))
    assert row.relmse_estimate is None and row.psnr is None


# --- One submission's files ----------------------------------------------------------------------

def test_write_submission_writes_every_file_of_a_graded_render(tmp_path):
    linear = np.linspace(0, 2, 32 * 24 * 3, dtype=np.float32).reshape(24, 32, 3)
    g = grade(linear, linear * np.float32(1.2))
    row = apply_grade(done_row(), g)
    scene = {"render": {"width": 32, "height": 24, "spp": 64}, "objects": []}
    write_submission(tmp_path / "alice", row, linear, scene, g, pass_flip=0.5)
    names = sorted(p.name for p in (tmp_path / "alice").iterdir())
    assert names == ["flip.png", "image.exr", "image.png", "prairielearn.json", "results.json",
                     "scene.json"]
    np.testing.assert_array_equal(read_image(tmp_path / "alice" / "image.exr"), linear)
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "alice" / "image.png")),
                                  to_display(linear))
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "alice" / "flip.png")),
                                  g.flip_map)
    assert json.loads((tmp_path / "alice" / "scene.json").read_text()) == scene
    results = json.loads((tmp_path / "alice" / "results.json").read_text())
    check_gradescope(results)
    assert "matches the reference" in by_name(results)


def test_write_submission_of_an_invalid_scene_writes_the_results_alone(tmp_path):
    # Over an earlier run's files (a rerun that turned invalid): none of them is left behind.
    write_submission(tmp_path / "m", done_row(), image(), {"objects": []}, grade(image(), image()))
    (tmp_path / "m" / "notes.txt").write_text("the staff's own file")
    write_submission(tmp_path / "m", invalid_row(), None, None, None, with_reference=True,
                     pass_flip=0.1)
    (tmp_path / "m" / "notes.txt").unlink()      # what it did not write, it leaves alone
    assert sorted(p.name for p in (tmp_path / "m").iterdir()) == ["prairielearn.json", "results.json"]
    assert json.loads((tmp_path / "m" / "prairielearn.json").read_text())["gradable"] is False
    results = json.loads((tmp_path / "m" / "results.json").read_text())
    assert "gradable" not in results and len(results["tests"]) == 3


def test_student_folders_stay_inside_the_output_folder_and_are_distinct(tmp_path):
    names = [student_dirname(s) for s in HOSTILE + ["\udc80", "x" * 299, "con"]]
    assert len(set(names)) == len(names)
    for name in names:
        assert name not in ("", ".", "..") and not name.startswith(".")
        assert "/" not in name and "\\" not in name and "\n" not in name
        assert len(name.encode("utf-8")) <= 255
        folder = tmp_path / name
        folder.mkdir()
        assert folder.resolve().parent == tmp_path.resolve()
    assert student_dirname("alice") == "alice" and student_dirname("علي حسن") == "علي حسن"
    assert student_dirname("..") == "%2E%2E" and student_dirname("%41") == "%2541"


# --- report.csv and report.json ------------------------------------------------------------------

def hostile_rows():
    rows = []
    for i, student in enumerate(HOSTILE):
        if i % 3 == 0:
            rows.append(invalid_row(student, errors=[f"{student}: must be a scene", "=1+1: <b>"]))
        elif i % 3 == 1:
            rows.append(failed_row(student))
        else:
            rows.append(done_row(student, warnings=["-weird warning"], notes=["@note"]))
    return rows


def test_csv_round_trips_hostile_ids_and_never_starts_a_cell_with_a_formula(tmp_path):
    rows = hostile_rows()
    write_csv(tmp_path / "report.csv", rows)
    raw = (tmp_path / "report.csv").read_bytes()
    assert raw.startswith("\ufeff".encode())        # Excel's cue that the file is UTF-8
    with open(tmp_path / "report.csv", encoding="utf-8-sig", newline="") as f:
        records = list(csv.reader(f))
    assert tuple(records[0]) == CSV_COLUMNS and len(records) == len(rows) + 1
    for record in records[1:]:
        for cell in record:
            assert not cell.startswith(("=", "+", "-", "@", "\t", "\r")), cell
    back = read_csv(tmp_path / "report.csv")
    assert [r["student"] for r in back] == HOSTILE
    assert back[0]["errors"] == f"{HOSTILE[0]}: must be a scene | =1+1: <b>"
    assert back[2]["warnings"] == "-weird warning" and back[2]["notes"] == "@note"
    assert back[2]["spp"] == "64" and back[2]["seconds"] == "1.25" and back[0]["spp"] == ""


def test_write_report_writes_the_report_files(tmp_path):
    rows = [done_row("alice"), invalid_row(), failed_row()]
    thumbs = {"alice": image(0.3), "mallory": None}
    paths = write_report(tmp_path, rows, thumbs, title="CS 101", options={"spp": 64, "seed": 7})
    assert sorted(p.name for p in paths) == ["canvas.csv", "contact_sheet.png", "index.html",
                                             "report.csv", "report.json"]
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["counts"] == {"done": 1, "invalid": 1, "failed": 1, "canceled": 0, "queued": 0,
                                "running": 0}
    assert report["options"] == {"spp": 64, "seed": 7} and report["title"] == "CS 101"
    assert [SubmissionRow(**r) for r in report["submissions"]] == rows
    assert [r["student"] for r in read_csv(tmp_path / "report.csv")] == ["alice", "mallory", "bob"]


def test_report_json_survives_lone_surrogates(tmp_path):
    rows = [done_row("\udc80bad")]
    write_report(tmp_path, rows, {}, title="t", options={})
    assert json.loads((tmp_path / "report.json").read_text())["submissions"][0]["student"] == "\udc80bad"


# --- Contact sheet -------------------------------------------------------------------------------

def test_contact_sheet_has_one_cell_per_row_and_draws_every_placeholder(tmp_path):
    rows = hostile_rows()
    thumbs = {r.student: image(0.2 + 0.01 * i) for i, r in enumerate(rows) if r.status == "done"}
    write_report(tmp_path, rows, thumbs, title="<b>CS 101</b> 😀", options={})
    sheet = np.asarray(Image.open(tmp_path / "contact_sheet.png").convert("RGB"))
    columns, n_rows, width, height = layout(len(rows))
    assert (columns, n_rows) == (6, 4) and sheet.shape == (height, width, 3)
    for index, row in enumerate(rows):
        x, y = cell_origin(index, columns)
        probe = sheet[y + THUMB_PX - 20, x + 4]     # off the placeholder's cross and text
        if row.status == "done":
            expected = to_display(thumbs[row.student][:1, :1])[0, 0]
            assert tuple(sheet[y + THUMB_PX // 2, x + THUMB_PX // 2]) == tuple(expected)
        else:
            assert tuple(probe) == PLACEHOLDER, (index, row.student)
        label = sheet[y + THUMB_PX: y + THUMB_PX + SHEET_LABEL_PX, x: x + THUMB_PX]
        assert (label != BACKGROUND).any(axis=2).sum() > 20, f"cell {index} has no label"
    # Past the last cell, nothing is drawn.
    x, y = cell_origin(len(rows), columns)
    assert (sheet[y: y + THUMB_PX, x: x + THUMB_PX] == BACKGROUND).all()


def test_contact_sheet_without_any_font_file_still_labels_hostile_ids(tmp_path, monkeypatch):
    monkeypatch.setattr(sheet_module, "SHEET_FONTS", ("/nonexistent/font.ttf",))
    sheet_module.font.cache_clear()
    try:
        write_report(tmp_path, hostile_rows(), {}, title="t", options={})
        assert Image.open(tmp_path / "contact_sheet.png").size == layout(len(HOSTILE))[2:]
    finally:
        sheet_module.font.cache_clear()


def test_labels_escape_what_the_font_cannot_draw():
    bitmap = ImageFont.load_default_imagefont()     # Latin-1 only
    assert drawable_text("café 中", bitmap) == "café \\u4e2d"
    face = sheet_module.font()
    assert drawable_text("a\nb\udc80", face) == "a\\nb\\udc80"
    assert drawable_text("\U0010fffd", face) == "\\U0010fffd"   # no font has it
    assert drawable_text("alice", face) == "alice"


def test_images_of_any_shape_get_a_square_thumbnail():
    for shape in ((3, 500, 3), (500, 3, 3), (1, 1, 3), (1000, 1000, 3)):
        assert sheet_module.thumbnail(np.ones(shape, np.float32)).size == (THUMB_PX, THUMB_PX)
    assert sheet_module.thumbnail(np.zeros((10, 10, 3), np.uint8)).size == (THUMB_PX, THUMB_PX)


# --- index.html ----------------------------------------------------------------------------------

class Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.attrs, self.text = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.attrs.extend((tag, name, value) for name, value in attrs)

    def handle_data(self, data):
        self.text.append(data)


def test_html_escapes_hostile_ids_and_errors_and_loads_nothing_from_outside():
    rows = hostile_rows()
    thumbs = {r.student: image(0.4) for r in rows if r.status == "done"}
    page = Page()
    page.feed(report_html(rows, thumbs, title="<script>x()</script>",
                          options={"<img src=x onerror=alert(1)>": "\"><script>"}))
    allowed = {"html", "head", "meta", "title", "style", "body", "h1", "h2", "p", "span", "table",
               "thead", "tbody", "tr", "th", "td", "button", "img", "div", "a", "ul", "li", "script"}
    assert set(page.tags) <= allowed
    assert page.tags.count("script") == 1 and page.tags.count("style") == 1
    assert page.tags.count("img") == sum(1 for r in rows)       # a thumbnail or placeholder each
    for tag, name, value in page.attrs:
        assert not name.startswith("on"), (tag, name, value)
        if name == "src":
            assert value.startswith("data:image/png;base64,")
        if name == "href":
            assert "://" not in value and not value.startswith("/") and ".." not in value.split("/")
    csp = [v for t, n, v in page.attrs if t == "meta" and n == "content" and "default-src" in v]
    assert csp and "default-src 'none'" in csp[0] and "unsafe-inline" not in csp[0]
    text = "".join(page.text)
    for student in HOSTILE:
        assert student in text
    assert "=1+1: <b>" in text and "\"><script>" in text and "<script>x()</script>" in text


def test_html_sort_keys_and_links_follow_the_rows(tmp_path):
    rows = [done_row("alice", flip=0.05), invalid_row("..")]
    page = Page()
    page.feed(report_html(rows, {"alice": image()}, title="t", options={}))
    hrefs = [v for t, n, v in page.attrs if n == "href"]
    assert "alice/image.png" in hrefs and "alice/flip.png" in hrefs
    assert "%252E%252E/results.json" in hrefs and not any(h.startswith("%252E%252E/image") for h in hrefs)
    sorts = [v for t, n, v in page.attrs if n == "data-sort"]
    assert "alice" in sorts and "0.05" in sorts


def test_index_html_shows_the_flip_maps_write_submission_left(tmp_path):
    ref = np.linspace(0, 1, 32 * 24 * 3, dtype=np.float32).reshape(24, 32, 3)
    graded = {}
    for student, factor in (("alice", 1.0), ("..", 1.5)):
        g = grade(ref * np.float32(factor), ref)
        graded[student] = apply_grade(done_row(student), g)
        write_submission(tmp_path / student_dirname(student), graded[student], ref * factor,
                         {}, g, pass_flip=0.1)
    rows = [graded["alice"], graded[".."], invalid_row()]
    write_report(tmp_path, rows, {"alice": ref, "..": ref}, title="t", options={})
    page = Page()
    page.feed((tmp_path / "index.html").read_text())
    assert sum(1 for t, n, v in page.attrs if t == "img" and n == "class" and v == "flipmap") == 2
    assert "%252E%252E/flip.png" in [v for t, n, v in page.attrs if n == "href"]
