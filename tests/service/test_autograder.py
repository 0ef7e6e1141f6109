"""`paintfarm autograder gradescope`: the zip in Gradescope's layout, and its run_autograder run
against a temporary root laid out as Gradescope lays it out (source, submission,
submission_metadata.json, results)."""
import json
import os
import shutil
import stat
import subprocess
import sys
import zipfile

from tests.service.conftest import ROOT
from tests.service.test_batches import paintfarm
from tests.service.test_report import check_gradescope

COURSE = ROOT / "examples" / "course"
EXAMPLE = ROOT / "examples" / "assignment.toml"


def test_gradescope_zip_layout_and_run_autograder(tmp_path):
    z = tmp_path / "autograder.zip"
    made = paintfarm("autograder", "gradescope", str(EXAMPLE), "-o", str(z))
    assert "autograder.zip" in made.stdout
    with zipfile.ZipFile(z) as zf:
        names = set(zf.namelist())
        assert {"setup.sh", "run_autograder", "assignment.json", "config.json",
                "reference/ada.json"} <= names       # at the zip's root, not in a folder
        for script in ("setup.sh", "run_autograder"):
            mode = zf.getinfo(script).external_attr >> 16
            assert mode & stat.S_IXUSR, f"{script} is not executable"
            assert zf.read(script).startswith(b"#!/usr/bin/env bash")
        assert b"pip install paintfarm" in zf.read("setup.sh")
        assignment = json.loads(zf.read("assignment.json"))
        assert assignment["reference"] == {"scene": "reference/ada.json"}
        # Gradescope's root: the zip's files in source/, the student's in submission/.
        root = tmp_path / "autograder"
        zf.extractall(root / "source")
    for script in ("setup.sh", "run_autograder"):
        (root / "source" / script).chmod(0o755)
    (root / "submission").mkdir()
    shutil.copy(COURSE / "ada.json", root / "submission" / "scene.json")
    (root / "submission_metadata.json").write_text(json.dumps({
        "id": 1, "created_at": "2026-12-17T10:00:00Z",
        "users": [{"email": "ada@example.edu", "id": 7, "name": "Ada"}],
        "assignment": {"title": "A3", "total_points": "12.0"}}))
    (root / "results").mkdir()
    env = {**os.environ, "PAINTFARM_AUTOGRADER_ROOT": str(root), "PAINTFARM_PYTHON": sys.executable,
           "PYTHONPATH": str(ROOT), "PAINTFARM_BATCH_REFERENCE_SPP": "64",
           "PAINTFARM_AUTOGRADER_WORKERS": "2"}
    run = subprocess.run([str(root / "source" / "run_autograder")], cwd=root, env=env,
                         capture_output=True, text=True, timeout=400)
    assert run.returncode == 0, run.stderr[-2000:]
    results = json.loads((root / "results" / "results.json").read_text())
    check_gradescope(results)
    assert len(results["tests"]) == 8 and "leaderboard" in results
    by = {t["name"]: t for t in results["tests"]}
    assert by["scene is valid"]["score"] == 1 and by["uses glass"]["score"] == 2
    # The submission is the reference scene itself: it matches it closely.
    assert by["close to the reference room"]["score"] > 2


def test_run_autograder_of_a_broken_submission_still_writes_results(tmp_path):
    z = tmp_path / "a.zip"
    paintfarm("autograder", "gradescope", str(EXAMPLE), "-o", str(z))
    root = tmp_path / "ag"
    with zipfile.ZipFile(z) as zf:
        zf.extractall(root / "source")
    (root / "submission").mkdir(parents=True)
    (root / "submission" / "scene.json").write_text('{"objects": [{"type": "sphere", "radius": -1}]}')
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, "-m", "service.course.autograder", "run", "--root", str(root)],
                   cwd=root, env=env, capture_output=True, text=True, timeout=300, check=True)
    results = json.loads((root / "results" / "results.json").read_text())
    check_gradescope(results)
    assert results["score"] == 0
    assert "objects[0]" in {t["name"]: t for t in results["tests"]}["scene is valid"]["output"]


def test_prairielearn_external_grader(tmp_path):
    """The question's tests/ folder, run as PrairieLearn runs it: /grade/tests/run.sh with the
    student's files in /grade/student, results in /grade/results/results.json."""
    root = tmp_path / "grade"
    paintfarm("autograder", "prairielearn", str(EXAMPLE), "-o", str(root / "tests"))
    assert (root / "tests" / "run.sh").stat().st_mode & stat.S_IXUSR
    (root / "student").mkdir()
    shutil.copy(COURSE / "ada.json", root / "student" / "scene.json")
    env = {**os.environ, "PAINTFARM_AUTOGRADER_ROOT": str(root), "PAINTFARM_PYTHON": sys.executable,
           "PYTHONPATH": str(ROOT), "PAINTFARM_BATCH_REFERENCE_SPP": "64",
           "PAINTFARM_AUTOGRADER_WORKERS": "2"}
    run = subprocess.run([str(root / "tests" / "run.sh")], cwd=root, env=env, capture_output=True,
                         text=True, timeout=400)
    assert run.returncode == 0, run.stderr[-2000:]
    results = json.loads((root / "results" / "results.json").read_text())
    assert results["gradable"] is True and 0 < results["score"] <= 1
    assert len(results["tests"]) == 8 and all("max_points" in t for t in results["tests"])
    assert [i["label"] for i in results["images"]] == ["render", "reference", "FLIP error map"]
    # An invalid scene: not gradable, with the errors.
    (root / "student" / "scene.json").write_text('{"objects": [{"type": "sphere", "radius": -1}]}')
    subprocess.run([str(root / "tests" / "run.sh")], cwd=root, env=env, capture_output=True,
                   text=True, timeout=400, check=True)
    results = json.loads((root / "results" / "results.json").read_text())
    assert results["gradable"] is False and any("objects[0]" in e for e in results["format_errors"])
