"""The OpenAPI document and the scene schema tell the truth."""
import json

import jsonschema
import pytest

from service.config import Settings
from service.scene_schema import SHIPPED_FILE, render_file
from tests.service.conftest import room
from tracer import builtin_scenes, load_scene


def test_shipped_scene_schema_is_up_to_date():
    assert SHIPPED_FILE.read_text() == render_file(), (
        "docs/scene.schema.json is stale: python -m service.scene_schema > docs/scene.schema.json")


def test_every_scene_field_is_described():
    schema = json.loads(render_file())
    missing = [f"{name}.{fld}" for name, d in schema["$defs"].items()
               for fld, prop in d.get("properties", {}).items() if not prop.get("description")]
    missing += [f"Scene.{fld}" for fld, p in schema["properties"].items() if not p.get("description")]
    assert not missing, f"add a `#:` comment in tracer/scene.py or a FIELD_NOTES entry: {missing}"


def test_scene_schema_accepts_the_builtin_scenes_and_rejects_what_the_tracer_rejects():
    validator = jsonschema.Draft202012Validator(json.loads(render_file()))
    for name in builtin_scenes():
        validator.validate(load_scene(name).model_dump(mode="json"))
    bad = room()
    bad["objects"][0]["material"] = {"type": "diffuse", "albedo": 1.5}  # a validator's range
    assert not validator.is_valid(bad)
    bad = room(spp=Settings().max_spp + 1)
    assert not validator.is_valid(bad)


def test_openapi_declares_scene_errors_and_media_types(server):
    with server.client() as c:
        doc = c.get("/openapi.json").json()
        schema = c.get("/scene.schema.json")
    assert schema.headers["content-type"].startswith("application/schema+json")
    assert schema.json()["$defs"].keys() <= doc["components"]["schemas"].keys()
    scene_ref = doc["components"]["schemas"]["JobCreate"]["properties"]["scene"]["allOf"][0]
    assert scene_ref == {"$ref": "#/components/schemas/Scene"}
    assert "HTTPValidationError" not in doc["components"]["schemas"]
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            for code, resp in op["responses"].items():
                if code.startswith("4"):
                    assert resp["content"]["application/json"]["schema"] == {
                        "$ref": "#/components/schemas/ErrorBody"}, (method, path, code)
    media = {p: list(ops["get"]["responses"]["200"]["content"]) for p, ops in doc["paths"].items()
             if "get" in ops and "content" in ops["get"]["responses"]["200"]}
    assert media["/jobs/{job_id}/image.png"] == ["image/png"]
    assert media["/jobs/{job_id}/image.exr"] == ["image/x-exr"]
    assert media["/jobs/{job_id}/convergence.csv"] == ["text/csv"]
    assert media["/jobs/{job_id}/events"] == ["text/event-stream"]
    assert {"404", "409", "304"} <= doc["paths"]["/jobs/{job_id}/image.png"]["get"]["responses"].keys()
    assert {"413", "422", "401", "429"} <= doc["paths"]["/jobs"]["post"]["responses"].keys()


@pytest.mark.parametrize("method,path", [("PUT", "/jobs/abc"), ("PATCH", "/jobs"),
                                         ("DELETE", "/health")])
def test_method_not_allowed_lists_every_method_of_the_path(server, method, path):
    with server.client() as c:
        doc = c.get("/openapi.json").json()
        r = c.request(method, path)
    assert r.status_code == 405 and r.json()["errors"][0].startswith("method:")
    documented = {m.upper() for m in doc["paths"][path.replace("abc", "{job_id}")]}
    assert set(r.headers["allow"].split(", ")) - {"HEAD"} == documented


def test_unknown_route_has_the_error_shape(server):
    with server.client() as c:
        r = c.get("/no/such/thing")
    assert r.status_code == 404 and r.json()["detail"][0]["field"] == "path"
