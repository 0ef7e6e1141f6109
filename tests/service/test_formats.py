"""The platforms' formats: Gradescope's results.json (leaderboard, visibility, nothing outside
the spec), PrairieLearn's results (gradable false with format_errors, score in [0, 1], tests
with points/max_points, images as PNG data URIs under 1 MB) and a Canvas import CSV."""
import base64
import csv
import io
import json

import numpy as np
from PIL import Image

from service.course.assignment import parse_assignment
from service.course.formats import canvas, gradescope, prairielearn
from service.course.report import SubmissionRow, score, write_submission

ASSIGNMENT = parse_assignment({"reference": {"job": "r"}, "leaderboard": True, "tests": [
    {"name": "valid", "points": 1, "rule": {"kind": "valid_scene"}},
    {"name": "clean", "points": 1, "visibility": "after_published",
     "rule": {"kind": "no_invalid_samples"}},
    {"name": "close", "points": 2, "rule": {"kind": "matches_reference", "metric": "psnr",
                                            "full_at": 40, "zero_at": 20}}]})


def done(**kw):
    return SubmissionRow(student="ana", status="done", spp=16, seconds=3.5, width=8, height=8,
                         flip=0.1, relmse_ref=0.02, psnr=30.0, **kw)


def invalid():
    return SubmissionRow(student="bo", status="invalid",
                         errors=["scene.objects[2].radius: must be > 0.0", "scene.camera.fov: must be < 180"])


def test_gradescope_results_follow_the_spec():
    r = gradescope.results(done(), ASSIGNMENT)
    assert set(r) == {"score", "execution_time", "output", "output_format", "test_output_format",
                      "tests", "leaderboard"}
    assert r["score"] == 3.0 and r["execution_time"] == 3.5
    assert [t["visibility"] for t in r["tests"]] == ["visible", "after_published", "visible"]
    assert all(set(t) == {"name", "score", "max_score", "status", "visibility", "output"}
               for t in r["tests"])
    assert r["leaderboard"] == [{"name": "render time (s)", "value": 3.5, "order": "asc"},
                                {"name": "FLIP", "value": 0.1, "order": "asc"}]
    # Markdown: each line of an output ends with a hard break.
    multi = gradescope.results(invalid(), ASSIGNMENT)["tests"][0]["output"]
    assert multi.count("  \n") == 2 and "objects[2].radius" in multi
    no_board = parse_assignment({"tests": [{"name": "v", "rule": {"kind": "valid_scene"}}]})
    assert "leaderboard" not in gradescope.results(done(), no_board)


def test_prairielearn_invalid_scene_is_not_gradable_with_format_errors():
    r = prairielearn.results(invalid(), ASSIGNMENT)
    assert r["gradable"] is False and "score" not in r
    assert r["format_errors"] == invalid().errors


def test_prairielearn_score_is_a_fraction_and_tests_have_points():
    r = prairielearn.results(done(), ASSIGNMENT, {"render": np.zeros((8, 8, 3), np.uint8)})
    assert r["gradable"] is True and r["score"] == 0.75    # 1 + 1 + 2 * 0.5 of 4
    assert [(t["name"], t["points"], t["max_points"]) for t in r["tests"]] == [
        ("valid", 1.0, 1.0), ("clean", 1.0, 1.0), ("close", 1.0, 2.0)]
    url = r["images"][0]["url"]
    assert r["images"][0]["label"] == "render" and url.startswith("data:image/png;base64,")
    png = base64.b64decode(url.split(",", 1)[1])
    assert Image.open(io.BytesIO(png)).size == (8, 8)


def test_prairielearn_images_are_downscaled_below_one_megabyte():
    noise = np.random.default_rng(0).integers(0, 256, (1024, 1024, 3), dtype=np.uint8)
    r = prairielearn.results(done(), ASSIGNMENT, {"render": noise, "reference": noise[::-1],
                                                  "FLIP error map": noise[:, ::-1]})
    size = len(json.dumps(r).encode())
    assert size < 1_000_000 and len(r["images"]) == 3
    for image in r["images"]:
        w, h = Image.open(io.BytesIO(base64.b64decode(image["url"].split(",", 1)[1]))).size
        assert max(w, h) <= 256


def test_write_submission_writes_prairielearn_results_with_the_pictures(tmp_path):
    from service.course.grading import grade
    image = np.full((16, 16, 3), 0.4, np.float32)
    ref = np.full((16, 16, 3), 0.5, np.float32)
    row = score(done(), with_reference=True, pass_flip=0.5)
    write_submission(tmp_path / "ana", row, image, {"objects": []}, grade(image, ref),
                     pass_flip=0.5, reference=ref)
    r = json.loads((tmp_path / "ana" / "prairielearn.json").read_text())
    assert [i["label"] for i in r["images"]] == ["render", "reference", "FLIP error map"]
    assert 0 <= r["score"] <= 1


def test_canvas_csv_imports_by_sis_login_with_the_points(tmp_path):
    rows = [score(done(), with_reference=True, pass_flip=0.5, assignment=ASSIGNMENT),
            score(invalid(), with_reference=True, pass_flip=0.5, assignment=ASSIGNMENT),
            SubmissionRow(student="=cmd|x", status="queued")]
    roster = tmp_path / "roster.csv"
    roster.write_text("student,name,id,sis_user_id,sis_login_id,section\n"
                      "ana,Ana Lima,1001,S1,alima,Sec 1\n", encoding="utf-8")
    canvas.write_csv(tmp_path / "c.csv", rows, assignment_name="A3", max_score=4,
                     roster=canvas.read_roster(roster))
    lines = list(csv.reader(open(tmp_path / "c.csv", encoding="utf-8", newline="")))
    assert lines[0] == ["Student", "ID", "SIS User ID", "SIS Login ID", "Section", "A3"]
    assert lines[1] == ["    Points Possible", "", "", "", "", "4"]
    assert lines[2] == ["Ana Lima", "1001", "S1", "alima", "Sec 1", "3"]
    assert lines[3] == ["bo", "", "", "bo", "", "0"]
    assert lines[4][0] == "'=cmd|x" and lines[4][5] == ""      # a formula is text; no score yet
