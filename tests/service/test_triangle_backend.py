"""The service says at start and on /health what triangles trace through; without Embree (turned
off, or a broken library) it says so in one log line and still renders meshes, through the
float64 BVH."""
import json
from pathlib import Path

import pytest

from tests.service.conftest import wait_job

ROOT = Path(__file__).resolve().parents[2]


def mesh_job() -> dict:
    """cornell_quad (triangle walls, a mesh, triangle lights), small: its kernels are the ones
    tests/tracer/test_embree.py compiles, for Embree and for the BVH."""
    d = json.loads((ROOT / "tests" / "data" / "cornell_quad.json").read_text())
    d["render"].update(width=12, height=12, spp=2)
    return d


@pytest.mark.parametrize("env, want", [
    ({}, "embree "),
    ({"PAINTFARM_EMBREE": "off"}, "float64 BVH (Embree unavailable: PAINTFARM_EMBREE=off)"),
    ({"PAINTFARM_EMBREE_LIBRARY": "/nonexistent/libembree4.so.4"},
     "float64 BVH (Embree unavailable: cannot load libembree4"),
], ids=["embree", "turned off", "broken library"])
def test_health_names_the_triangle_backend_and_meshes_render(make_server, env, want):
    import tracer
    if not env and not tracer.embree_available():
        pytest.skip(tracer.triangle_backend())
    server = make_server(workers=1, env=env)
    with server.client() as c:
        assert c.get("/health").json()["triangles"].startswith(want)
        job = c.post("/jobs", json={"scene": mesh_job()}).json()
        done = wait_job(c, job["id"])
        assert done["status"] == "done", done
    log = server.log.read_text()
    lines = [line for line in log.splitlines() if "triangles trace through" in line]
    if env:
        assert len(lines) == 1 and "meshes render, more slowly" in lines[0], log[-2000:]
    else:
        assert not lines  # at the default log level (warning) a working Embree says nothing
