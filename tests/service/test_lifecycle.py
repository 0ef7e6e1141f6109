"""Stopping and starting: signals mid-compile and mid-job leave no process behind, a stopped job
resumes bit for bit, and damaged files found at start are said (a log line naming them) and
repaired (rendered again to the same bits, written again, or the job failed with its reason)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from service.course.report import read_csv
from tests.service.conftest import ROOT, free_port, room, wait_job
from tests.service.test_api import direct, exr_pixels
from tests.service.test_batches import wait_batch
from tests.service.test_submissions import COURSE
from tracer import read_image

#: The issue's bounds: a stopping service exits within this many seconds of SIGTERM, and its
#: processes (however it died) are gone this many seconds later.
EXIT_S = 2.0
ORPHANS_GONE_S = 5.0


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of a process, None once it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return fields[0], int(fields[1])


def descendants(root: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            st = _stat(int(entry.name))
            if st:
                children.setdefault(st[1], []).append(int(entry.name))
    out, todo = [], [root]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def still_running(pids: list[int]) -> list[int]:
    """The pids that are live processes (a zombie has exited; init reaps it)."""
    return [p for p in pids if (st := _stat(p)) is not None and st[0] not in "ZX"]


def wait_gone(pids: list[int], timeout: float = ORPHANS_GONE_S) -> list[int]:
    deadline = time.monotonic() + timeout
    while (left := still_running(pids)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


def wait_children(pid: int, at_least: int, timeout: float = 60.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while len(kids := still_running(descendants(pid))) < at_least:
        assert time.monotonic() < deadline, f"only {kids} under {pid}"
        time.sleep(0.1)
    return kids


def stop(proc: subprocess.Popen, sig: int) -> float:
    """Send sig to the process alone (not its group: the children must notice by themselves);
    seconds until it exited."""
    t0 = time.monotonic()
    os.kill(proc.pid, sig)
    proc.wait(timeout=30)
    return time.monotonic() - t0


pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_service_stopped_mid_compile_leaves_no_process(make_server, tmp_path, sig):
    # An empty kernel cache: the job's kernel must compile, in a compile process of its own.
    server = make_server(env={"PAINTFARM_CACHE_DIR": str(tmp_path / "empty-cache")})
    with server.client() as c:
        job = c.post("/jobs", json={"scene": room(16, 16, spp=4)}).json()
        wait_job(c, job["id"], until=("running",))
        # 2 workers, the resource tracker and the compile process
        kids = wait_children(server.proc.pid, server.workers + 2)
        assert c.get(f"/jobs/{job['id']}").json()["progress"]["passes_done"] == 0  # compiling
    took = stop(server.proc, sig)
    if sig == signal.SIGTERM:
        assert took < EXIT_S, f"the service took {took:.2f} s to stop"
    assert wait_gone(kids) == [], f"left behind: {still_running(kids)}"


def test_ctrl_c_to_the_process_group_starts_no_process_on_the_way_out(make_server):
    """Ctrl-C in a terminal signals the service, its fork server and its workers at once. The
    pool must not replace the workers it sees die (a new fork server and worker each, ~1 s of
    CPU, just before the service stops them)."""
    server = make_server()
    with server.client() as c:
        job = c.post("/jobs", json={"scene": room(16, 16, spp=2)}).json()
        assert wait_job(c, job["id"])["status"] == "done"
    before = set(still_running(descendants(server.proc.pid)))
    os.killpg(server.proc.pid, signal.SIGINT)
    started = set()
    deadline = time.monotonic() + 30
    while server.proc.poll() is None and time.monotonic() < deadline:
        started |= set(still_running(descendants(server.proc.pid))) - before
        time.sleep(0.02)
    assert server.proc.poll() is not None, "the service did not stop"
    assert not started, f"started while stopping: {started}"
    assert wait_gone(list(before)) == []


def test_sigterm_mid_job_exits_at_once_and_the_job_resumes_bit_for_bit(make_server, tmp_path):
    server = make_server()
    # 8 passes: stopped after the 3rd (7 spp), with 193 of 200 spp (0.45 M samples) to go.
    scene = room(48, 48, spp=200)
    with server.client() as c:
        job = c.post("/jobs", json={"scene": scene, "tile_size": 16}).json()
        before = wait_job(c, job["id"], check=lambda j: j["progress"]["passes_done"] >= 3)
        assert before["status"] == "running"
    kids = still_running(descendants(server.proc.pid))
    took = stop(server.proc, signal.SIGTERM)
    assert took < EXIT_S, f"the service took {took:.2f} s to stop"
    assert wait_gone(kids) == []
    server.start()
    with server.client() as c:
        resumed = c.get(f"/jobs/{job['id']}").json()
        assert resumed["progress"]["spp_done"] >= before["progress"]["spp_done"]
        done = wait_job(c, job["id"], timeout=180)
        assert done["status"] == "done" and done["progress"]["spp_done"] == 200
        img = exr_pixels(c.get(f"/jobs/{job['id']}/image.exr").content, tmp_path)
    assert np.array_equal(img, direct(scene))


def test_damaged_films_are_found_logged_and_rendered_again_bit_for_bit(make_server, tmp_path):
    server = make_server()
    posts = {"truncated": {"scene": room(24, 24, spp=24), "tile_size": 16},
             # adaptive: its passes shape its image, so the replay must take the same passes
             "overwritten": {"scene": room(24, 24, spp=48), "tile_size": 16, "adaptive": True},
             "deleted": {"scene": room(16, 16, spp=8)}}
    images, ids = {}, {}
    with server.client() as c:
        for name, body in posts.items():
            ids[name] = c.post("/jobs", json=body).json()["id"]
        for name, job_id in ids.items():
            assert wait_job(c, job_id)["status"] == "done"
            images[name] = exr_pixels(c.get(f"/jobs/{job_id}/image.exr").content, tmp_path)
    kids = still_running(descendants(server.proc.pid))
    server.kill9()
    assert wait_gone(kids) == []
    films = {name: server.data_dir / "jobs" / job_id / "film.npz" for name, job_id in ids.items()}
    data = films["truncated"].read_bytes()
    films["truncated"].write_bytes(data[:len(data) // 2])
    films["overwritten"].write_bytes(np.random.default_rng(1).bytes(films["overwritten"].stat().st_size))
    films["deleted"].unlink()
    log_start = server.log.stat().st_size
    server.start()
    with server.client() as c:
        for name, job_id in ids.items():
            job = wait_job(c, job_id)
            assert job["status"] == "done", job
            assert any("rendered again from the scene and seed" in w and "same bits" in w
                       for w in job["warnings"]), job["warnings"]
            img = exr_pixels(c.get(f"/jobs/{job_id}/image.exr").content, tmp_path)
            assert np.array_equal(img, images[name]), name
    log = server.log.read_text(errors="replace")[log_start:]
    for name, job_id in ids.items():
        word = {"truncated": "unreadable", "overwritten": "unreadable", "deleted": "missing"}[name]
        assert f"job {job_id}: film {films[name]} is {word}" in log, log


def _course_zip(path: Path) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("ada.json", json.dumps(room(24, 24, spp=8)))
        zf.writestr("bo.json", json.dumps({"objects": [{"type": "cube"}]}))  # invalid
        for p in (COURSE / "lena").iterdir():  # a mesh file beside the scene
            zf.write(p, f"lena/{p.name}")
    return path


def test_damaged_batch_files_are_written_again_and_a_job_without_its_scene_fails(make_server,
                                                                                  tmp_path):
    server = make_server()
    with server.client() as c:
        b = c.post("/batches", data={"tile_size": "16", "spp": "8", "size": "24x24"},
                   files={"file": ("c.zip", _course_zip(tmp_path / "c.zip").read_bytes())}).json()
        done = wait_batch(c, b["id"])
        assert done["counts"]["done"] == 2
        rows = {s["student"]: s for s in done["submissions"]}
    root = server.data_dir / "batches" / b["id"]
    out = root / "out"
    ada_image = read_image(out / "ada" / "image.exr")
    report_before = read_csv(out / "report.csv")
    bo_results = json.loads((out / "bo" / "results.json").read_text())
    server.kill9()
    (out / "ada" / "image.exr").unlink()
    (out / "bo" / "results.json").write_text("{")
    csv_bytes = (out / "report.csv").read_bytes()
    (out / "report.csv").write_bytes(csv_bytes[:len(csv_bytes) // 2])
    lena_job = rows["lena"]["job_id"]
    (server.data_dir / "jobs" / lena_job / "film.npz").unlink()
    for p in (root / "input" / "lena").iterdir():  # its mesh gone: it cannot render again
        p.unlink()
    log_start = server.log.stat().st_size
    server.start()
    with server.client() as c:
        again = wait_batch(c, b["id"])
        assert again["status"] == "done"
        lena = c.get(f"/jobs/{lena_job}").json()
        assert lena["status"] == "failed" and "cannot render again" in lena["error"], lena
        assert c.get(f"/jobs/{lena_job}/image.png").status_code == 409
    assert np.array_equal(read_image(out / "ada" / "image.exr"), ada_image)
    assert json.loads((out / "bo" / "results.json").read_text()) == bo_results
    assert read_csv(out / "report.csv") == report_before
    log = server.log.read_text(errors="replace")[log_start:]
    assert f"batch {b['id']}: {out / 'ada' / 'image.exr'} is missing" in log, log
    assert f"batch {b['id']}: {out / 'report.csv'} is damaged" in log, log
    assert f"batch {b['id']}: {out / 'bo' / 'results.json'} is damaged" in log, log
    assert f"job {lena_job}: film" in log and "marked failed" in log, log


def test_a_damaged_database_stops_the_start_with_a_clear_error(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    db = data / "paintfarm.sqlite3"
    db.write_bytes(b"this is not a database" * 200)
    run = subprocess.run([sys.executable, "-m", "service.cli", "serve", "--port", str(free_port()),
                          "--data-dir", str(data), "--workers", "1"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr
    assert str(db) in run.stderr and "damaged" in run.stderr and "move the file" in run.stderr
    assert "Traceback" not in run.stderr, run.stderr


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_paintfarm_batch_stopped_mid_compile_leaves_no_process(tmp_path, sig):
    course = tmp_path / "course"
    course.mkdir()
    (course / "ada.json").write_text(json.dumps(room(16, 16, spp=4)))
    env = {**os.environ, "PAINTFARM_CACHE_DIR": str(tmp_path / "empty-cache")}
    proc = subprocess.Popen([sys.executable, "-m", "service.cli", "batch", str(course), "-o",
                             str(tmp_path / "out"), "--workers", "2", "--quiet"], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        kids = wait_children(proc.pid, 4)  # 2 workers, the resource tracker, the compile process
        took = stop(proc, sig)
        if sig == signal.SIGTERM:
            assert took < EXIT_S, f"paintfarm batch took {took:.2f} s to stop"
        assert wait_gone(kids) == [], f"left behind: {still_running(kids)}"
    finally:
        if proc.poll() is None:
            proc.kill()
