"""Assignments end to end: `paintfarm batch --assignment` and POST /batches with one, over real
processes and real HTTP; every test with its points and output in results.json, the CSV, the
JSON report and the page."""
import json
import os
import shutil

from service.course.report import read_csv
from tests.service.conftest import ROOT, room
from tests.service.test_batches import paintfarm, wait_batch

COURSE = ROOT / "examples" / "course"
EXAMPLE = ROOT / "examples" / "assignment.toml"


def test_cli_batch_with_an_assignment_file(tmp_path):
    sub = tmp_path / "in"
    sub.mkdir()
    for name in ("ada.json", "jo.json", "eve.json"):
        shutil.copy(COURSE / name, sub / name)
    shutil.copytree(COURSE / "lena", sub / "lena")
    assignment = tmp_path / "a.toml"
    assignment.write_text(EXAMPLE.read_text().replace('scene = "course/ada.json"',
                                                      f'scene = "{COURSE / "ada.json"}"'))
    out = tmp_path / "out"
    env = {**os.environ, "PAINTFARM_BATCH_REFERENCE_SPP": "64"}
    paintfarm("batch", str(sub), "-o", str(out), "--assignment", str(assignment), "--workers", "2",
              "--quiet", env=env)
    report = {r["student"]: r for r in read_csv(out / "report.csv")}
    assert report["ada"]["spp"] == "8" and report["ada"]["width"] == "48"   # the budget
    assert report["ada"]["max_score"] == "12.0"
    ada = json.loads((out / "ada" / "results.json").read_text())
    names = [t["name"] for t in ada["tests"]]
    assert names == ["scene is valid", "renders without invalid samples", "renders within the budget",
                     "has a light", "at least 6 objects", "fewer than 5000 triangles", "uses glass",
                     "close to the reference room"]
    tests = {t["name"]: t for t in ada["tests"]}
    assert tests["uses glass"]["score"] == 2 and tests["close to the reference room"]["visibility"] \
        == "after_due_date"
    flip = float(report["ada"]["flip"])
    expected = 4 * min(1.0, max(0.0, (0.5 - flip) / (0.5 - 0.05)))
    assert abs(tests["close to the reference room"]["score"] - expected) < 1e-5
    assert abs(ada["score"] - sum(t["score"] for t in ada["tests"])) < 1e-6
    assert [e["name"] for e in ada["leaderboard"]] == ["render time (s)", "FLIP"]
    assert tests["at least 6 objects"]["score"] == 1 and "has 10 objects" in \
        tests["at least 6 objects"]["output"]
    lena = {t["name"]: t for t in json.loads((out / "lena" / "results.json").read_text())["tests"]}
    assert lena["fewer than 5000 triangles"]["score"] == 1 and "has 4 triangles" in \
        lena["fewer than 5000 triangles"]["output"]
    eve = json.loads((out / "eve" / "results.json").read_text())
    assert eve["score"] == 0 and all(t["score"] == 0 for t in eve["tests"])
    assert "uses glass: 2/2" in report["ada"]["tests"]
    rows = {r["student"]: r for r in json.loads((out / "report.json").read_text())["submissions"]}
    assert len(rows["ada"]["tests"]) == 8
    page = (out / "index.html").read_text()
    for name in names:
        assert name in page


def test_cli_batch_with_a_bad_assignment_names_the_field(tmp_path):
    bad = tmp_path / "a.json"
    bad.write_text(json.dumps({"tests": [{"name": "x", "points": -2, "rule": {"kind": "valid_scene"}}]}))
    run = paintfarm("batch", str(COURSE), "-o", str(tmp_path / "o"), "--assignment", str(bad),
                    check=False)
    assert run.returncode == 2
    assert "--assignment: tests[0].points: Input should be greater than or equal to 0" in run.stderr


def test_service_batch_with_an_assignment(server):
    assignment = {"budget": {"spp": 4, "size": "32x32"}, "tests": [
        {"name": "valid", "points": 3, "rule": {"kind": "valid_scene"}},
        {"name": "many objects", "points": 2, "visibility": "hidden",
         "rule": {"kind": "feature", "feature": "objects", "at_least": 100}}]}
    with server.client() as c:
        bad = c.post("/batches", json={"submissions": [{"student": "a", "scene": room()}],
                                       "assignment": {"tests": [{"name": "x", "rule": {
                                           "kind": "feature", "feature": "wood"}}]}})
        assert bad.status_code == 422
        assert bad.json()["detail"][0]["field"] == "assignment.tests[0].rule.feature"
        r = c.post("/batches", json={"submissions": [{"student": "a", "scene": room(48, 48, spp=64)}],
                                     "assignment": assignment})
        assert r.status_code == 202, r.text
        b = wait_batch(c, r.json()["id"])
        row = b["submissions"][0]
        assert row["spp"] == 4 and row["width"] == 32
        assert row["score"] == 3 and row["max_score"] == 5
        assert [(t["name"], t["score"], t["visibility"]) for t in row["tests"]] == [
            ("valid", 3, "visible"), ("many objects", 0, "hidden")]
        # The same assignment as a form field of the multipart upload.
        import io
        import zipfile
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            zf.writestr("bo.json", json.dumps(room()))
        r = c.post("/batches", data={"assignment": json.dumps(assignment)},
                   files={"file": ("s.zip", buf.getvalue(), "application/zip")})
        assert r.status_code == 202, r.text
        b = wait_batch(c, r.json()["id"])
        assert b["submissions"][0]["max_score"] == 5 and b["submissions"][0]["spp"] == 4
