"""Deliberately killed processes: workers, the service itself; a real Dask cluster."""
import os
import signal
import time

import numpy as np

from tests.service.conftest import room, wait_job
from tests.service.test_api import direct, exr_pixels


def test_killed_worker_tiles_run_again_and_the_image_is_unchanged(make_server, tmp_path):
    server = make_server()
    scene = room(96, 64, spp=300)  # long enough that the kill lands mid-tile
    with server.client() as c:
        job = c.post("/jobs", json={"scene": scene, "tile_size": 16}).json()
        wait_job(c, job["id"], check=lambda j: j["progress"]["passes_done"] >= 2)
        victim = c.get("/health").json()["worker_pids"][0]
        os.kill(victim, signal.SIGKILL)  # mid-tile: every worker is busy during a pass
        done = wait_job(c, job["id"])
        assert done["status"] == "done", done
        health = c.get("/health").json()
        assert victim not in health["worker_pids"] and len(health["worker_pids"]) == 2
        assert health["worker_restarts"] == 1
        img = exr_pixels(c.get(f"/jobs/{job['id']}/image.exr").content, tmp_path)
    assert np.array_equal(img, direct(scene))


def test_a_tile_that_kills_workers_fails_its_job_alone(make_server):
    server = make_server(env={"PAINTFARM_FAULT_KILL_TILE": "40x40@16,16"})
    with server.client() as c:
        bad = c.post("/jobs", json={"scene": room(40, 40, spp=4), "tile_size": 16}).json()
        good = c.post("/jobs", json={"scene": room(32, 32, spp=4), "tile_size": 16}).json()
        bad, good = wait_job(c, bad["id"]), wait_job(c, good["id"])
        assert bad["status"] == "failed" and bad["stop_reason"] == "failed"
        assert "tile at (16, 16)" in bad["error"] and "killed 3 worker processes" in bad["error"]
        assert good["status"] == "done"
        after = c.post("/jobs", json={"scene": room(16, 16, spp=2)}).json()
        assert wait_job(c, after["id"])["status"] == "done"  # the pool survived


def test_killed_service_resumes_from_its_last_pass(make_server, tmp_path):
    server = make_server()
    # 8 passes: the kill lands after the 4th, with 185 of 200 spp (0.76 M samples) to go.
    scene = room(64, 64, spp=200)
    with server.client() as c:
        finished = c.post("/jobs", json={"scene": room(16, 16, spp=4)}).json()
        wait_job(c, finished["id"])
        job = c.post("/jobs", json={"scene": scene, "tile_size": 32}).json()
        before = wait_job(c, job["id"], check=lambda j: j["progress"]["passes_done"] >= 4)
    server.kill9()
    time.sleep(0.5)
    server.start()
    with server.client() as c:
        resumed = c.get(f"/jobs/{job['id']}").json()
        assert resumed["status"] in ("queued", "running", "done")
        assert resumed["progress"]["spp_done"] >= before["progress"]["spp_done"]
        done = wait_job(c, job["id"], timeout=180)
        assert done["status"] == "done" and done["progress"]["spp_done"] == 200
        img = exr_pixels(c.get(f"/jobs/{job['id']}/image.exr").content, tmp_path)
        old = c.get(f"/jobs/{finished['id']}").json()  # nothing finished is lost
        assert old["status"] == "done"
        assert c.get(f"/jobs/{finished['id']}/image.png").status_code == 200
    assert np.array_equal(img, direct(scene))


def test_killed_service_resumes_an_adaptive_job_bit_for_bit(make_server, tmp_path):
    """The film carries the next pass's allocation basis, so a resumed adaptive job allocates as
    an unbroken one: its image is the tracer's adaptive render."""
    from service.config import Settings
    from tests.helpers import render_passes
    from tracer import parse_scene, pass_schedule
    server = make_server()
    # 11 passes: the kill lands after the 6th (63 spp), with 5 adaptive passes (1.4 M samples)
    # still to allocate from the film's carried basis.
    scene = room(64, 64, spp=400)
    with server.client() as c:
        job = c.post("/jobs", json={"scene": scene, "tile_size": 32, "adaptive": True}).json()
        before = wait_job(c, job["id"], check=lambda j: j["progress"]["passes_done"] >= 6)
    server.kill9()
    assert before["status"] == "running"
    time.sleep(0.5)
    server.start()
    with server.client() as c:
        assert c.get(f"/jobs/{job['id']}").json()["status"] in ("queued", "running")
        done = wait_job(c, job["id"], timeout=180)
        assert done["status"] == "done" and done["progress"]["spp_done"] == 400
        img = exr_pixels(c.get(f"/jobs/{job['id']}/image.exr").content, tmp_path)
    s = Settings()
    film = render_passes(parse_scene(scene), pass_schedule(400, s.first_pass_spp, s.pass_growth,
                                                           s.pass_max_spp), 32)
    assert film.taken.min() < film.taken.max()
    assert np.array_equal(img, film.image().astype(np.float32))


def test_dask_cluster_gives_the_same_image(make_server, tmp_path):
    server = make_server(cluster=True, workers=2)
    scene = room(48, 40, spp=10)
    with server.client() as c:
        assert c.get("/health").json()["backend"] == "dask"
        job = c.post("/jobs", json={"scene": scene, "tile_size": 16}).json()
        done = wait_job(c, job["id"], timeout=180)
        assert done["status"] == "done", done
        img = exr_pixels(c.get(f"/jobs/{job['id']}/image.exr").content, tmp_path)
    assert np.array_equal(img, direct(scene))


def test_unreadable_film_does_not_stop_the_service(make_server, tmp_path):
    server = make_server()
    with server.client() as c:
        job = c.post("/jobs", json={"scene": room(32, 32, spp=3000)}).json()
        wait_job(c, job["id"], check=lambda j: j["progress"]["passes_done"] >= 2)
    server.kill9()
    (server.data_dir / "jobs" / job["id"] / "film.npz").write_bytes(b"not a film")
    server.start()
    with server.client() as c:
        j = c.get(f"/jobs/{job['id']}").json()
        assert any("film unreadable" in w for w in j["warnings"])
        c.post(f"/jobs/{job['id']}/cancel")
        assert wait_job(c, job["id"])["status"] == "canceled"
