"""The job lifecycle and the API contract against a real server over real HTTP."""
import json

import numpy as np
import pytest

from tests.helpers import render
from tests.service.conftest import room, wait_job
from tracer import parse_scene, read_image


def exr_pixels(content: bytes, tmp_path) -> np.ndarray:
    p = tmp_path / "img.exr"
    p.write_bytes(content)
    return read_image(p)


def direct(scene: dict) -> np.ndarray:
    return render(parse_scene(scene), tile_size=16).image().astype(np.float32)


def test_job_lifecycle(server, tmp_path):
    scene = room(spp=12)
    with server.client() as c:
        r = c.post("/jobs", json={"scene": scene, "tile_size": 16, "name": "room"})
        assert r.status_code == 202
        job = r.json()
        assert r.headers["location"] == f"/jobs/{job['id']}"
        assert job["status"] in ("queued", "running") and job["name"] == "room"
        assert job["adaptive"] is False  # a plain spp job: spp means spp
        done = wait_job(c, job["id"])
        assert done["status"] == "done" and done["stop_reason"] == "spp"
        p = done["progress"]
        assert (p["spp_done"], p["spp_target"], p["fraction"]) == (12, 12, 1.0)
        assert p["passes_done"] == p["passes_total"] >= 3
        assert done["samples_per_s"] > 0 and done["rays_per_s"] > 0 and done["invalid_samples"] == 0
        assert [pt["spp"] for pt in done["convergence"]][-1] == 12

        exr = c.get(f"/jobs/{job['id']}/image.exr")
        assert exr.status_code == 200 and exr.headers["content-type"] == "image/x-exr"
        # The service's image is the tracer's, bit for bit, whatever tiles and passes it used.
        assert np.array_equal(exr_pixels(exr.content, tmp_path), direct(scene))

        png = c.get(f"/jobs/{job['id']}/image.png", params={"exposure": -1})
        assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
        again = c.get(f"/jobs/{job['id']}/image.png", params={"exposure": -1},
                      headers={"If-None-Match": png.headers["etag"]})
        assert again.status_code == 304 and "last-modified" in png.headers

        assert any(j["id"] == job["id"] for j in c.get("/jobs", params={"status": "done"}).json())
        assert all(j["id"] != job["id"] for j in c.get("/jobs", params={"status": "queued"}).json())
        csv = c.get(f"/jobs/{job['id']}/convergence.csv")
        assert csv.text.splitlines()[0] == "elapsed_s,spp,relmse,rmse"
        assert len(c.get(f"/jobs/{job['id']}/convergence.json").json()) == p["passes_done"]

        assert c.delete(f"/jobs/{job['id']}").status_code == 204
        assert c.get(f"/jobs/{job['id']}").status_code == 404


def test_progressive_image_after_first_pass(server, tmp_path):
    with server.client() as c:
        job = c.post("/jobs", json={"scene": room(96, 96, spp=2000), "tile_size": 32}).json()
        early = c.get(f"/jobs/{job['id']}/image.png")
        first = wait_job(c, job["id"], check=lambda j: j["progress"]["passes_done"] >= 1)
        assert first["status"] == "running" and first["eta_s"] is not None
        img = exr_pixels(c.get(f"/jobs/{job['id']}/image.exr").content, tmp_path)
        assert img.shape == (96, 96, 3) and np.isfinite(img).all() and img.mean() > 0.1
        assert early.status_code in (200, 409)
        # Cancel: it stops, keeps its image, and cannot be canceled twice.
        assert c.post(f"/jobs/{job['id']}/cancel").status_code == 200
        end = wait_job(c, job["id"])
        assert end["status"] == "canceled" and end["stop_reason"] == "canceled"
        assert c.post(f"/jobs/{job['id']}/cancel").status_code == 409
        assert c.get(f"/jobs/{job['id']}/image.png").status_code == 200


def test_server_sent_events(server):
    with server.client() as c:
        # Long enough (several passes) that the stream opens before the job ends.
        job = c.post("/jobs", json={"scene": room(48, 48, spp=64)}).json()
        events = []
        with c.stream("GET", f"/jobs/{job['id']}/events") as stream:
            for line in stream.iter_lines():
                if line.startswith("event: "):
                    events.append(line[7:])
                if line.startswith("data: ") and events[-1] == "end":
                    assert json.loads(line[6:])["status"] == "done"
                    break
        assert events[-1] == "end" and "progress" in events


def test_time_limit_and_target_error_stop_a_job(server):
    with server.client() as c:
        a = c.post("/jobs", json={"scene": room(64, 64, spp=100000), "time_limit_s": 1.5}).json()
        b = c.post("/jobs", json={"scene": room(32, 32, spp=100000), "target_error": 0.05}).json()
        a, b = wait_job(c, a["id"]), wait_job(c, b["id"])
        assert a["status"] == "done" and a["stop_reason"] == "time_limit"
        assert a["elapsed_s"] < 6.0
        assert b["status"] == "done" and b["stop_reason"] == "target_error"
        assert b["convergence"][-1]["relmse"] <= 0.05
        # Both sample adaptively by default; the mean spp is close to the nominal (equal-cost) spp.
        for j in (a, b):
            p = j["progress"]
            assert j["adaptive"] is True and 0.5 < p["spp_mean"] / p["spp_done"] < 2.0, p


def test_adaptive_job_is_the_tracers_adaptive_render_bit_for_bit(server, tmp_path):
    from service.config import Settings
    from tests.helpers import render_passes
    from tracer import pass_schedule
    scene = room(48, 48, spp=40)
    with server.client() as c:
        r = c.post("/jobs", json={"scene": scene, "tile_size": 16, "adaptive": True})
        assert r.status_code == 202 and r.json()["adaptive"] is True
        done = wait_job(c, r.json()["id"])
        assert done["status"] == "done" and done["progress"]["spp_done"] == 40
        img = exr_pixels(c.get(f"/jobs/{done['id']}/image.exr").content, tmp_path)
        bad = c.post("/jobs", json={"scene": scene, "adaptive": "yes"})
        assert bad.status_code == 422 and any(e.startswith("adaptive") for e in bad.json()["errors"])
    s = Settings()
    film = render_passes(parse_scene(scene), pass_schedule(40, s.first_pass_spp, s.pass_growth,
                                                           s.pass_max_spp), 16)
    assert film.taken.min() < film.taken.max()
    assert done["progress"]["spp_mean"] == pytest.approx(film.mean_spp, abs=1e-3)
    assert np.array_equal(img, film.image().astype(np.float32))


def test_priority_and_fair_sharing(server):
    # A big job does not starve a small one submitted after it.
    with server.client() as c:
        big = c.post("/jobs", json={"scene": room(128, 128, spp=3000)}).json()
        small = c.post("/jobs", json={"scene": room(16, 16, spp=16), "priority": 5}).json()
        s = wait_job(c, small["id"], timeout=60)
        assert s["status"] == "done"
        assert c.get(f"/jobs/{big['id']}").json()["status"] == "running"
        c.post(f"/jobs/{big['id']}/cancel")
        wait_job(c, big["id"])


BAD = [
    ({"scene": {"objects": [{"type": "sphere", "center": [0, 0, 0], "radius": -1,
                             "material": {"type": "diffuse"}}]}}, "scene.objects[0].radius"),
    ({"scene": {"objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 0],
                             "material": {"type": "diffuse"}}]}}, "scene.objects[0].normal"),
    ({"scene": {"render": {"width": "wide"}}}, "scene.render.width"),
    ({"scene": {"render": {"width": 100000, "height": 100000}}}, "scene.render"),
    ({"scene": {"render": {"spp": 10**9}}}, "scene.render.spp"),
    ({"scene": {}, "tile_size": 0}, "tile_size"),
    ({"scene": {}, "priority": "high"}, "priority"),
    ({"scene": {}, "surprise": True}, "surprise"),
    ({"scene": "nope"}, "scene"),
    ({}, "scene"),
]


@pytest.mark.parametrize("body,field", BAD)
def test_bad_input_names_the_field(server, body, field):
    with server.client() as c:
        r = c.post("/jobs", json=body)
        assert r.status_code == 422, r.text
        assert any(e.startswith(field) for e in r.json()["errors"]), r.json()


@pytest.mark.parametrize("raw,field", [
    (b'{"scene": {"camera": {"fov": NaN}}}', "scene.camera.fov"),
    (b'{"scene": {"camera": {"position": [0, Infinity, 0]}}}', "scene.camera.position"),
    (b'{"scene": {"objects": [', "body"),
    (b'not json at all', "body"),
    (b'{"scene": {}, "time_limit_s": -Infinity}', "time_limit_s"),
])
def test_malformed_json_and_non_finite_numbers(server, raw, field):
    with server.client() as c:
        r = c.post("/jobs", content=raw, headers={"content-type": "application/json"})
        assert r.status_code == 422, r.text
        assert any(e.startswith(field) for e in r.json()["errors"]), r.json()


def test_limits_and_unknown_jobs(server):
    with server.client() as c:
        big = b'{"scene": {"name": "' + b"x" * (5 << 20) + b'"}}'
        r = c.post("/jobs", content=big, headers={"content-type": "application/json"})
        assert r.status_code == 413 and "limit" in r.json()["errors"][0]
        assert c.get("/jobs/nope").status_code == 404
        assert c.get("/jobs/nope/image.png").status_code == 404
        assert c.get("/jobs", params={"status": "sleeping"}).status_code == 422
        assert c.get("/jobs/x/image.png", params={"exposure": "nan"}).status_code == 422
        assert c.get("/health").json()["status"] == "ok"  # still serving after all of it
        assert c.get("/docs").status_code == 200
        assert "/jobs" in c.get("/openapi.json").json()["paths"]


def test_infinite_variance_roulette_is_warned_about(server):
    furnace = {"objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 5.0, "material": {
        "type": "diffuse", "albedo": 0.96, "emission": 1.0}}],
        "render": {"width": 8, "height": 8, "spp": 2, "russian_roulette": {"mode": "fixed"}}}
    with server.client() as c:
        # The scene is compiled for its warnings off the request path: they reach the job's
        # view soon after the 202.
        job = c.post("/jobs", json={"scene": furnace}).json()
        seen = wait_job(c, job["id"], check=lambda v: v["warnings"])
        assert any("infinite variance" in w for w in seen["warnings"]), seen["warnings"]
        # The job's own compile, when it starts, adds none a second time.
        assert len(seen["warnings"]) == len(set(seen["warnings"]))
        furnace["render"]["russian_roulette"]["mode"] = "throughput"
        calm = c.post("/jobs", json={"scene": furnace}).json()
        assert wait_job(c, calm["id"])["warnings"] == []
