"""Batches end to end: `paintfarm batch` as staff run it, /batches over real HTTP, reruns that
reproduce every bit, a service killed mid-batch, and hostile uploads answered per submission."""
import csv
import io
import json
import re
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from service.course.report import read_csv
from tests.service.conftest import ROOT, room
from tests.service.test_submissions import COURSE, GOOD, make_zip
from tracer import read_image

#: A small budget so the example course renders in seconds.
BUDGET = ["--spp", "8", "--size", "48x48", "--workers", "2", "--quiet"]
#: The same budget on one worker process (the reruns: the same bits, and one process's start
#: and kernel loads fewer).
ONE_WORKER = [*BUDGET[:-2], "1", "--quiet"]
VALID = {"ada", "bjørn", "chen", "jo", "kofi", "lena", "nora", "oscar"}  # lena: a mesh from an OBJ file;
# kofi: a sky map; nora: a textured OBJ (vt, a PNG texture, a checkerboard floor); oscar: conductors, rough glass


def paintfarm(*args, check=True, env=None):
    return subprocess.run([sys.executable, "-m", "service.cli", *args], cwd=ROOT, check=check,
                          capture_output=True, text=True, timeout=1200, env=env)


def statuses(report: list[dict]) -> dict[str, str]:
    return {r["student"]: r["status"] for r in report}


@pytest.fixture(scope="module")
def cli_course(tmp_path_factory) -> tuple[subprocess.CompletedProcess, Path]:
    """`paintfarm batch` of the example course at BUDGET and seed 3, run once for the file: the
    run the first test checks, and the local render the service's and the remote CLI's images
    are compared with (the first test renders it a second time and checks the same bits)."""
    out = tmp_path_factory.mktemp("cli-course") / "out"
    return paintfarm("batch", str(COURSE), "-o", str(out), *BUDGET, "--seed", "3"), out


def test_cli_batch_renders_the_course_and_writes_every_report_file(cli_course, tmp_path):
    run, out = cli_course
    assert run.returncode == 0
    last = run.stdout.strip().splitlines()[-1]
    assert re.fullmatch(rf"batch: 15 submissions: 8 done, 7 invalid, 0 failed, 0 canceled in "
                        rf"[0-9.]+ s; report in {re.escape(str(out))}", last), last
    report = read_csv(out / "report.csv")
    assert len(report) == 15
    st = statuses(report)
    assert {k for k, v in st.items() if v == "done"} == VALID
    assert all(v == "invalid" for k, v in st.items() if k not in VALID)
    chen = next(r for r in report if r["student"] == "chen")
    assert (chen["width"], chen["height"], chen["spp"]) == ("48", "36", "8")
    assert "size capped from 1024x768 to 48x36" in chen["notes"]
    for student in VALID:
        d = out / student
        img = read_image(d / "image.exr")
        assert img.shape[2] == 3 and np.isfinite(img).all() and img.mean() > 0
        assert (d / "image.png").read_bytes()[:4] == b"\x89PNG"
        scene = json.loads((d / "scene.json").read_text())
        assert scene["render"]["spp"] == 8 and scene["camera"]["fov"] == 90  # defaults filled in
        res = json.loads((d / "results.json").read_text())
        assert res["score"] == 2 and [t["name"] for t in res["tests"]] == [
            "scene is valid", "renders without invalid samples"]
    eve = json.loads((out / "eve" / "results.json").read_text())
    assert eve["score"] == 0 and "gradable" not in eve
    assert "scene.objects[0].radius: must be > 0.0" in eve["tests"][0]["output"]
    assert json.loads((out / "report.json").read_text())["counts"]["invalid"] == 7
    assert (out / "contact_sheet.png").read_bytes()[:4] == b"\x89PNG"
    html = (out / "index.html").read_text()
    assert "bjørn" in html and "scene: the scene file is empty" in html

    # A rerun of the batch, and of one submission alone, give the same bits (regrades), on one
    # worker where the first run had two.
    again = tmp_path / "again"
    paintfarm("batch", str(COURSE), "-o", str(again), *ONE_WORKER, "--seed", "3")
    one = tmp_path / "one"
    (one / "in").mkdir(parents=True)
    shutil.copy(COURSE / "jo.json", one / "in" / "jo.json")
    paintfarm("batch", str(one / "in"), "-o", str(one / "out"), *ONE_WORKER, "--seed", "3")
    for student in VALID:
        assert np.array_equal(read_image(out / student / "image.exr"),
                              read_image(again / student / "image.exr")), student
    assert np.array_equal(read_image(out / "jo" / "image.exr"),
                          read_image(one / "out" / "jo" / "image.exr"))
    other_seed = tmp_path / "seed4"
    paintfarm("batch", str(one / "in"), "-o", str(other_seed), *ONE_WORKER, "--seed", "4")
    assert not np.array_equal(read_image(out / "jo" / "image.exr"),
                              read_image(other_seed / "jo" / "image.exr"))


def test_cli_grades_against_a_reference_scene(tmp_path):
    out = tmp_path / "out"
    sub = tmp_path / "in"
    sub.mkdir()
    shutil.copy(COURSE / "ada.json", sub / "ada.json")
    shutil.copy(COURSE / "jo.json", sub / "jo.json")
    env = {**__import__("os").environ, "PAINTFARM_BATCH_REFERENCE_SPP": "64"}
    paintfarm("batch", str(sub), "-o", str(out), *BUDGET, "--reference-scene",
              str(COURSE / "ada.json"), "--pass-flip", "0.5", env=env)
    report = {r["student"]: r for r in read_csv(out / "report.csv")}
    ada, jo = report["ada"], report["jo"]
    for row in (ada, jo):
        assert float(row["flip"]) >= 0 and float(row["psnr"]) > 0 and float(row["relmse_ref"]) >= 0
    # ada is the reference scene at fewer samples; jo swapped the mirror and the glass sphere.
    assert float(ada["flip"]) < float(jo["flip"])
    assert float(ada["relmse_ref"]) < float(jo["relmse_ref"])
    res = json.loads((out / "ada" / "results.json").read_text())
    assert [t["name"] for t in res["tests"]][-1] == "matches the reference"
    assert res["tests"][-1]["status"] == "passed" and res["score"] == 3
    assert (out / "ada" / "flip.png").read_bytes()[:4] == b"\x89PNG"
    same = paintfarm("compare", str(out / "ada" / "image.exr"), str(out / "ada" / "image.exr"))
    assert same.stdout.startswith("relmse 0  flip 0  psnr")


def test_cli_exits_2_when_the_batch_cannot_run(tmp_path):
    missing = paintfarm("batch", str(tmp_path / "nothing"), "-o", str(tmp_path / "o"), check=False)
    assert missing.returncode == 2 and "does not exist" in missing.stderr
    bad = paintfarm("batch", str(COURSE), "-o", str(tmp_path / "o"), "--spp", "0", check=False)
    assert bad.returncode == 2 and "--spp" in bad.stderr
    (tmp_path / "x.zip").write_bytes(b"not a zip")
    junk = paintfarm("batch", str(tmp_path / "x.zip"), "-o", str(tmp_path / "o"), check=False)
    assert junk.returncode == 2 and "neither a folder nor a .zip" in junk.stderr


def zip_course(path: Path, extra: dict | None = None) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in sorted(COURSE.rglob("*")):
            if p.is_file():
                zf.write(p, "course/" + p.relative_to(COURSE).as_posix())  # a wrapping folder
        for name, data in (extra or {}).items():
            zf.writestr(name, data)
    return path


def wait_batch(c, batch_id, timeout=900.0, check=None) -> dict:
    deadline = time.time() + timeout
    while time.time() < deadline:
        b = c.get(f"/batches/{batch_id}").json()
        if (check and check(b)) or (not check and b["status"] in ("done", "canceled")):
            return b
        time.sleep(0.1)
    raise AssertionError(f"batch {batch_id} still {b['status']}: {b['counts']}")


def test_service_batch_upload_with_hostile_entries_report_and_results(server, cli_course,
                                                                       tmp_path):
    z = zip_course(tmp_path / "course.zip", {
        "course/../../slip.json": GOOD, "course/bomb/scene.json": GOOD,
        "course/bomb/mesh.obj": b"\0" * (32 << 20)})
    with server.client() as c:
        r = c.post("/batches", data={"spp": "8", "size": "48x48", "seed": "3"},
                   files={"file": ("course.zip", z.read_bytes(), "application/zip")})
        assert r.status_code == 202, r.text
        assert r.headers["location"] == f"/batches/{r.json()['id']}"
        b = wait_batch(c, r.json()["id"])
        rows = {s["student"]: s for s in b["submissions"]}
        assert b["status"] == "done" and b["progress"] == 1.0
        assert b["counts"]["done"] == 8 and b["counts"]["invalid"] == len(rows) - 8
        assert "refused as a zip bomb" in rows["bomb"]["errors"][0]
        assert any("path escapes" in e for s in rows.values() for e in s["errors"])
        for s in rows.values():
            if s["status"] == "done":
                job = c.get(f"/jobs/{s['job_id']}").json()
                assert job["status"] == "done" and job["progress"]["spp_done"] == 8

        report = c.get(f"/batches/{b['id']}/report.csv")
        assert report.status_code == 200 and report.headers["content-type"].startswith("text/csv")
        table = list(csv.DictReader(io.StringIO(report.content.decode("utf-8-sig"))))
        assert {t["student"] for t in table} == set(rows)
        assert c.get(f"/batches/{b['id']}/report.json").json()["counts"]["done"] == 8
        sheet = c.get(f"/batches/{b['id']}/contact_sheet.png")
        assert sheet.headers["content-type"] == "image/png" and sheet.content[:4] == b"\x89PNG"
        results = zipfile.ZipFile(io.BytesIO(c.get(f"/batches/{b['id']}/results.zip").content))
        names = set(results.namelist())
        assert {"report.csv", "report.json", "contact_sheet.png", "index.html"} <= names
        assert all(f"{s}/image.exr" in names for s in VALID) and "eve/results.json" in names
        assert any(x["id"] == b["id"] for x in c.get("/batches").json())

        # The same batch as the CLI renders it: bit for bit (the seed is the batch's and the id's).
        cli = cli_course[1]
        exr = tmp_path / "ada.exr"
        exr.write_bytes(results.read("ada/image.exr"))
        assert np.array_equal(read_image(exr), read_image(cli / "ada" / "image.exr"))

        # Rerun one submission: a new job, the same image.
        again = c.post(f"/batches/{b['id']}/submissions/ada/rerun")
        assert again.status_code == 200
        b2 = wait_batch(c, b["id"])
        ada2 = next(s for s in b2["submissions"] if s["student"] == "ada")
        assert ada2["job_id"] != rows["ada"]["job_id"] and ada2["status"] == "done"
        first = c.get(f"/jobs/{rows['ada']['job_id']}/image.exr").content
        assert c.get(f"/jobs/{ada2['job_id']}/image.exr").content == first
        assert c.post(f"/batches/{b['id']}/submissions/nobody/rerun").status_code == 404
        assert c.get("/batches/nope").status_code == 404


def test_cli_batch_on_a_server_downloads_the_same_report(server, cli_course, tmp_path):
    out = tmp_path / "remote"
    run = paintfarm("batch", str(COURSE), "-o", str(out), "--server", server.url, "--spp", "8",
                    "--size", "48x48", "--seed", "3", "--quiet")
    assert run.stdout.strip().splitlines()[-1].startswith("batch: 15 submissions: 8 done, 7 invalid")
    assert {r["student"] for r in read_csv(out / "report.csv")} == {
        p.name.removesuffix(".json") for p in COURSE.iterdir()}
    local = cli_course[1]  # the same course, budget and seed, rendered here
    for student in VALID:
        assert np.array_equal(read_image(out / student / "image.exr"),
                              read_image(local / student / "image.exr")), student
    down = paintfarm("batch", str(COURSE), "-o", str(out), "--server", "http://127.0.0.1:9",
                     check=False)
    assert down.returncode == 2 and "--server" in down.stderr


def test_a_job_posted_beside_a_batch_runs_first(server):
    """Batch jobs run at priority -1: what a person posts and watches is not stuck behind them."""
    subs = [{"student": f"s{i}", "scene": room(64, 64, spp=400)} for i in range(3)]
    with server.client() as c:
        b = c.post("/batches", json={"submissions": subs}).json()
        wait_batch(c, b["id"], check=lambda x: x["counts"]["running"] >= 1)
        job = c.post("/jobs", json={"scene": room(32, 32, spp=16)}).json()
        from tests.service.conftest import wait_job
        assert wait_job(c, job["id"])["status"] == "done"
        batch = c.get(f"/batches/{b['id']}").json()
        assert batch["counts"]["done"] < 3  # the job finished while the batch still rendered
        c.post(f"/batches/{b['id']}/cancel")
        wait_batch(c, b["id"])


def test_service_batch_json_bad_options_and_cancel(server):
    with server.client() as c:
        bad = c.post("/batches", json={"submissions": [{"student": "a", "scene": room()}],
                                       "spp": 0, "size": "big", "colour": 1})
        assert bad.status_code == 422
        fields = {d["field"] for d in bad.json()["detail"]}
        assert {"spp", "size", "colour"} <= fields
        empty = c.post("/batches", json={"submissions": []})
        assert empty.status_code == 422 and empty.json()["detail"][0]["field"] == "submissions"
        no_file = c.post("/batches", data={"spp": "4"}, files={"other": ("x", b"x")})
        assert no_file.status_code == 422
        # What Starlette's form parser refuses is answered as this route's errors, not its 400.
        many = c.post("/batches", data={f"f{i}": "{}" for i in range(40)},
                      files={"file": ("c.zip", b"x")})
        assert many.status_code == 422 and "too many form fields" in many.text, many.text
        two = c.post("/batches", files=[("file", ("a.zip", b"x")), ("file", ("b.zip", b"y"))])
        assert two.status_code == 422 and two.json()["detail"][0]["field"] == "file", two.text
        big = c.post("/batches", data={"assignment": "x" * (2 << 20)},
                     files={"file": ("c.zip", b"x")})
        assert big.status_code == 413 and big.json()["detail"][0]["field"] == "body", big.text
        subs = [{"student": f"s{i}", "scene": room(64, 64, spp=2000)} for i in range(3)]
        subs.append({"student": "../../etc", "scene": room()})
        subs.append({"student": "bad", "scene": {"objects": [{"type": "cube"}]}})
        r = c.post("/batches", json={"submissions": subs, "name": "long one"})
        assert r.status_code == 202, r.text
        b = r.json()
        rows = {s["student"]: s for s in b["submissions"]}
        assert rows["bad"]["status"] == "invalid" and rows["bad"]["errors"][0].startswith("scene.objects[0]")
        assert rows["../../etc"]["status"] == "queued"  # any Unicode id is an id; its folder is escaped
        wait_batch(c, b["id"], check=lambda x: x["counts"]["running"] >= 1)
        assert c.post(f"/batches/{b['id']}/cancel").status_code == 200
        done = wait_batch(c, b["id"])
        assert done["status"] == "canceled"
        assert done["counts"]["canceled"] >= 1 and done["counts"]["done"] + done["counts"]["canceled"] == 4
        assert c.post(f"/batches/{b['id']}/cancel").status_code == 409


def test_killed_service_finishes_the_batch_with_every_submission_once(make_server, tmp_path):
    server = make_server()
    z = tmp_path / "course.zip"
    with zipfile.ZipFile(z, "w") as zf:
        for i in range(5):
            zf.writestr(f"student{i}.json", json.dumps(room(48, 48, spp=64 * (1 + i % 3))))
        for p in (COURSE / "lena").iterdir():  # a mesh file: the restarted job must find it again
            zf.write(p, f"lena/{p.name}")
    with server.client() as c:
        b = c.post("/batches", data={"tile_size": "16", "spp": "128", "size": "48x48"},
                   files={"file": ("c.zip", z.read_bytes())}).json()
        wait_batch(c, b["id"], check=lambda x: x["counts"]["done"] >= 1 and x["counts"]["done"] < 6)
    server.kill9()
    server.start()
    with server.client() as c:
        done = wait_batch(c, b["id"])
        assert done["status"] == "done" and done["counts"]["done"] == 6, done["submissions"]
        table = read_csv_text(c.get(f"/batches/{b['id']}/report.csv").content)
        assert sorted(t["student"] for t in table) == sorted(s["student"] for s in b["submissions"])
        jobs = c.get("/jobs").json()
        # One job per submission: none was rendered a second time from scratch.
        assert len([j for j in jobs if j["id"].startswith(b["id"])]) == 6
        assert {s["job_id"] for s in done["submissions"]} == {s["job_id"] for s in b["submissions"]}
        for s in done["submissions"]:
            job = c.get(f"/jobs/{s['job_id']}").json()
            # Every job came back from its record, lena's with its mesh file found again.
            assert job["status"] == "done" and job["error"] is None, job
            assert job["progress"]["spp_done"] == s["spp"]


def read_csv_text(content: bytes) -> list[dict]:
    return list(csv.DictReader(io.StringIO(content.decode("utf-8-sig"))))


def test_batches_are_for_staff_tokens_and_their_jobs_are_the_staff_s(make_server):
    from tests.service.test_auth import bearer, token
    server = make_server(workers=1)
    staff = token(server.data_dir, "add", "prof", "--role", "staff")
    student = token(server.data_dir, "add", "sam", "--role", "student")
    with server.client() as c:
        body = {"submissions": [{"student": "a", "scene": room(16, 16, spp=2)}]}
        assert c.post("/batches", json=body).status_code == 401
        r = c.post("/batches", json=body, headers=bearer(student))
        assert r.status_code == 403 and r.json()["detail"][0]["field"] == "authorization"
        b = c.post("/batches", json=body, headers=bearer(staff)).json()
        assert b["owner"] == "prof"
        assert c.get(f"/batches/{b['id']}", headers=bearer(student)).status_code == 403
        assert c.get(f"/batches/{b['id']}/report.csv", headers=bearer(student)).status_code == 403
        job_id = b["submissions"][0]["job_id"]
        assert c.get(f"/jobs/{job_id}", headers=bearer(staff)).json()["owner"] == "prof"
        assert c.get(f"/jobs/{job_id}", headers=bearer(student)).status_code == 404


def test_the_watcher_never_takes_a_job_being_created_for_a_deleted_one(tmp_path):
    """A batch is registered before its jobs exist (its record names them first, for restarts):
    the watcher must wait for them, not fail their rows as 'deleted'. Creation is slowed here
    to many watcher intervals."""
    from service.course.batches import WATCH_INTERVAL_S, BatchManager, BatchOptions
    from service.config import Settings
    from service.jobs.manager import JobManager
    from service.jobs.store import Store
    settings = Settings(data_dir=tmp_path, workers=1, prewarm=False, max_running_jobs=0)
    store = Store(tmp_path)
    jobs = JobManager(settings, None, store)  # nothing runs: max_running_jobs=0
    real_create = jobs.create

    def slow_create(*args, **kw):
        time.sleep(3 * WATCH_INTERVAL_S)
        return real_create(*args, **kw)

    jobs.create = slow_create
    batches = BatchManager(settings, jobs, store)
    try:
        b = batches.create(None, BatchOptions(), scenes=[(f"s{i}", room(8, 8, spp=1)) for i in range(3)])
        time.sleep(3 * WATCH_INTERVAL_S)
        assert [r.status for r in b.record.rows] == ["queued"] * 3, b.record.rows
    finally:
        batches.shutdown()
        jobs.shutdown()
        store.close()
