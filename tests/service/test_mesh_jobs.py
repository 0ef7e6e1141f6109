"""Triangle and mesh scenes through the service: posted as plain JSON (inline meshes only)."""
import json
from pathlib import Path

from tests.service.conftest import wait_job

DATA = Path(__file__).resolve().parents[1] / "data"


def test_cornell_quad_renders_through_the_service(server):
    scene = json.loads((DATA / "cornell_quad.json").read_text())
    scene["render"].update(width=32, height=32, spp=4)
    with server.client() as c:
        r = c.post("/jobs", json={"scene": scene, "tile_size": 16})
        assert r.status_code == 202, r.text
        done = wait_job(c, r.json()["id"], timeout=300)
        assert done["status"] == "done", done
        assert done["invalid_samples"] == 0 and done["progress"]["spp_done"] == 4
        assert c.get(f"/jobs/{done['id']}/image.png").status_code == 200


def test_mesh_file_and_bad_mesh_posted_as_json_name_their_field(server):
    mesh = {"type": "mesh", "file": "model.obj", "material": {"type": "diffuse"}}
    bad = {"type": "mesh", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 3]],
           "material": {"type": "diffuse"}}
    with server.client() as c:
        r = c.post("/jobs", json={"scene": {"objects": [mesh, bad]}})
        assert r.status_code == 422, r.text
        errors = r.json()["errors"]
        assert any(e.startswith("scene.objects[0].file: mesh files are only allowed") for e in errors), errors
        assert any(e.startswith("scene.objects[1].faces[0]: index 3 is out of range") for e in errors), errors
        assert c.get("/health").json()["status"] == "ok"
