"""A Gradescope autograder zip of an assignment (and PrairieLearn's external-grader tests/
folder), and the runner their entrypoints call.

`paintfarm autograder gradescope ASSIGNMENT -o autograder.zip` writes Gradescope's layout
(gradescope/autograder_samples docs/specs.md): setup.sh (installs paintfarm), run_autograder
(reads /autograder/submission, writes /autograder/results/results.json), the assignment as JSON
and the files its reference names. Inside Gradescope the zip's files are /autograder/source.

The runner grades the one submission as a one-student batch: locally (the image's cores), or on a
paintfarm service with --server/--token (the token travels inside the zip: use a staff token made
for this assignment, and revoke it afterwards). The student id is the submitter's email from
/autograder/submission_metadata.json (Gradescope writes it), else "student".
"""
from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from service.course.assignment import AssignmentError, load_assignment

#: What setup.sh installs when --package is not given.
DEFAULT_PACKAGE = "paintfarm"
#: Gradescope's root; PAINTFARM_AUTOGRADER_ROOT replaces it (tests lay a temporary one out).
GRADESCOPE_ROOT = "/autograder"

SETUP_SH = """#!/usr/bin/env bash
# Gradescope runs this once while it builds the autograder's image.
set -euo pipefail
apt-get update
apt-get install -y python3 python3-pip python3-venv fonts-dejavu-core
python3 -m venv /opt/paintfarm
/opt/paintfarm/bin/pip install --upgrade pip
/opt/paintfarm/bin/pip install {package}
"""

RUN_AUTOGRADER = """#!/usr/bin/env bash
# Gradescope runs this for each submission (working directory /autograder).
set -uo pipefail
ROOT="${PAINTFARM_AUTOGRADER_ROOT:-/autograder}"
PY="${PAINTFARM_PYTHON:-/opt/paintfarm/bin/python}"
exec "$PY" -m service.course.autograder run --root "$ROOT" --source "$ROOT/source"
"""


def _bundle(assignment_file, server, token) -> tuple[dict[str, bytes], dict]:
    """The assignment as JSON with its reference files, and the runner's config."""
    assignment, base = load_assignment(assignment_file)
    data = assignment.model_dump(mode="json", exclude_none=True)
    files: dict[str, bytes] = {}
    ref = assignment.reference
    if ref is not None and ref.file:
        name = "reference/" + Path(ref.file).name
        files[name] = _read(base / ref.file, "reference.file")
        data["reference"] = {"file": name}
    if ref is not None and isinstance(ref.scene, str):
        name = "reference/" + Path(ref.scene).name
        files[name] = _read(base / ref.scene, "reference.scene")
        data["reference"] = {"scene": name}
    files["assignment.json"] = (json.dumps(data, indent=2) + "\n").encode()
    files["config.json"] = (json.dumps({"server": server, "token": token}, indent=2) + "\n").encode()
    return files, data


def build_gradescope_zip(assignment_file: str | Path, out: str | Path, *, server: str | None = None,
                         token: str | None = None, package: str = DEFAULT_PACKAGE) -> list[str]:
    """Write the zip; returns the names inside it. Raises AssignmentError for a bad file."""
    files, _ = _bundle(assignment_file, server, token)
    names = ["setup.sh", "run_autograder", *sorted(files)]
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        _add(zf, "setup.sh", SETUP_SH.format(package=package).encode(), executable=True)
        _add(zf, "run_autograder", RUN_AUTOGRADER.encode(), executable=True)
        for name, content in sorted(files.items()):
            _add(zf, name, content)
    return names


PRAIRIELEARN_RUN = """#!/usr/bin/env bash
# PrairieLearn's external grader entrypoint ("entrypoint": "/grade/tests/run.sh" in the
# question's info.json, an image with paintfarm installed): grades /grade/student and writes
# /grade/results/results.json.
set -uo pipefail
ROOT="${PAINTFARM_AUTOGRADER_ROOT:-/grade}"
PY="${PAINTFARM_PYTHON:-python3}"
exec "$PY" -m service.course.autograder run --platform prairielearn --root "$ROOT" \
    --source "$(dirname "$0")"
"""


def build_prairielearn(assignment_file: str | Path, out_dir: str | Path, *,
                       server: str | None = None, token: str | None = None) -> list[str]:
    """A question's tests/ folder for PrairieLearn's external grading: run.sh, the assignment,
    its reference files. Returns the names written."""
    files, _ = _bundle(assignment_file, server, token)
    out_dir = Path(out_dir)
    files["run.sh"] = PRAIRIELEARN_RUN.encode()
    for name, content in files.items():
        (out_dir / name).parent.mkdir(parents=True, exist_ok=True)
        (out_dir / name).write_bytes(content)
    (out_dir / "run.sh").chmod(0o755)
    return sorted(files)


def _read(path: Path, field: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as err:
        raise AssignmentError([f"{field}: cannot read {path} ({err.strerror})"]) from None


def _add(zf: zipfile.ZipFile, name: str, content: bytes, executable: bool = False) -> None:
    info = zipfile.ZipInfo(name, date_time=(2024, 1, 1, 0, 0, 0))
    mode = 0o755 if executable else 0o644
    info.external_attr = (stat.S_IFREG | mode) << 16
    info.compress_type = zipfile.ZIP_DEFLATED
    zf.writestr(info, content)


#: Per platform: (the student's files, the results file, the per-submission file the runner
#: copies out of the batch's output).
PLATFORMS = {"gradescope": ("submission", "results/results.json", "results.json"),
             "prairielearn": ("student", "results/results.json", "prairielearn.json")}


def _student(root: Path) -> str:
    try:
        meta = json.loads((root / "submission_metadata.json").read_text(encoding="utf-8"))
        user = (meta.get("users") or [{}])[0]
        return str(user.get("email") or user.get("id") or "student")
    except (OSError, ValueError, AttributeError, IndexError):
        return "student"


def _write_results(path: Path, results: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")


def run(root: Path, source: Path, platform: str = "gradescope") -> int:
    """Grade the platform's submission folder under root; write its results file (always, even
    when grading itself failed)."""
    from service.course.report import student_dirname
    submission, results_name, produced_name = PLATFORMS[platform]
    results_path = root / results_name
    config = json.loads((source / "config.json").read_text(encoding="utf-8"))
    student = _student(root)
    with tempfile.TemporaryDirectory(prefix="paintfarm-autograder-") as tmp:
        course = Path(tmp) / "course"
        shutil.copytree(root / submission, course / student_dirname(student))
        out = Path(tmp) / "out"
        cmd = [sys.executable, "-m", "service.cli", "batch", str(course), "-o", str(out),
               "--assignment", str(source / "assignment.json"), "--quiet"]
        if os.environ.get("PAINTFARM_AUTOGRADER_WORKERS"):
            cmd += ["--workers", os.environ["PAINTFARM_AUTOGRADER_WORKERS"]]
        if config.get("server"):
            cmd += ["--server", config["server"]]
            if config.get("token"):
                cmd += ["--token", config["token"]]
        run = subprocess.run(cmd, capture_output=True, text=True, cwd=source)
        sys.stdout.write(run.stdout)
        sys.stderr.write(run.stderr)
        produced = out / student_dirname(student) / produced_name
        if run.returncode == 0 and produced.is_file():
            _write_results(results_path, json.loads(produced.read_text(encoding="utf-8")))
            return 0
    message = "The autograder could not grade this submission; the staff can see why in its stdout."
    if platform == "prairielearn":
        _write_results(results_path, {"gradable": False, "format_errors": [message]})
    else:
        _write_results(results_path, {"score": 0.0, "execution_time": 0.0, "output_format": "md",
                                      "output": message, "tests": []})
    return 1


def main(argv: list[str] | None = None) -> int:
    import argparse
    p = argparse.ArgumentParser(prog="python -m service.course.autograder")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="grade a Gradescope submission (run_autograder calls this)")
    r.add_argument("--root", default=GRADESCOPE_ROOT)
    r.add_argument("--source", default=None)
    r.add_argument("--platform", choices=sorted(PLATFORMS), default="gradescope")
    args = p.parse_args(argv)
    root = Path(args.root)
    return run(root, Path(args.source) if args.source else root / "source", args.platform)


if __name__ == "__main__":
    sys.exit(main())
