"""The OpenAPI document and the scene schema tell the truth."""
import json

import jsonschema
import pytest

from service.config import Settings
from service.api.scene_schema import SHIPPED_FILE, render_file
from tests.service.conftest import room, wait_job
from tracer import builtin_scenes, load_scene


def test_shipped_scene_schema_is_up_to_date():
    assert SHIPPED_FILE.read_text() == render_file(), (
        "docs/scene.schema.json is stale: python -m service.api.scene_schema > docs/scene.schema.json")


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
    # Tokens are off on this server: no 401 is declared (test_schemathesis checks the mode with tokens).
    assert {"413", "422", "429"} <= doc["paths"]["/jobs"]["post"]["responses"].keys()
    assert "401" not in doc["paths"]["/jobs"]["post"]["responses"]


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


def test_pages_newest_first_without_the_curve(server):
    with server.client() as c:
        made = [c.post("/jobs", json={"scene": room(8, 8, spp=1), "name": f"p{i}"}).json()["id"]
                for i in range(5)]
        seen, cursor, pages = [], None, 0
        while True:
            r = c.get("/jobs", params={"limit": 2, **({"cursor": cursor} if cursor else {})})
            assert r.status_code == 200 and len(r.json()) <= 2
            assert all("convergence" not in j and "progress" in j for j in r.json())
            seen += r.json()
            pages += 1
            cursor = r.headers.get("x-next-cursor")
            if cursor is None:
                assert "link" not in r.headers
                break
            assert r.headers["link"].endswith('; rel="next"') and f"cursor={cursor}" in r.headers["link"]
        ids = [j["id"] for j in seen]
        assert len(ids) == len(set(ids)) and set(made) <= set(ids) and pages >= 3
        created = [j["created_at"] for j in seen]
        assert created == sorted(created, reverse=True)
        assert ids[:5] == made[::-1]  # newest first
        for j in made:
            wait_job(c, j)
        done = c.get("/jobs", params={"status": "done", "limit": 500}).json()
        assert set(made) <= {j["id"] for j in done} and all(j["status"] == "done" for j in done)
        r = c.get("/jobs", params={"cursor": "garbage"})
        assert r.status_code == 422 and r.json()["errors"][0].startswith("query.cursor")
        assert c.get("/jobs", params={"limit": 0}).status_code == 422


def test_oversized_bodies_get_413_however_they_are_sent(server):
    import urllib.error
    import urllib.request
    big = b'{"scene": {"name": "' + b"x" * (28 << 20) + b'"}}'
    # urllib writes the whole body before it reads: it must still read the 413, not a reset.
    req = urllib.request.Request(server.url + "/jobs", data=big, method="POST",
                                 headers={"Content-Type": "application/json"})
    try:
        urllib.request.urlopen(req, timeout=60)
        raise AssertionError("accepted a 28 MB body")
    except urllib.error.HTTPError as err:
        assert err.code == 413 and "PAINTFARM_MAX_BODY_BYTES" in json.loads(err.read())["errors"][0]

    def chunks(total: int, size: int = 1 << 16):
        for i in range(0, total, size):
            yield b" " * min(size, total - i)

    with server.client() as c:
        r = c.post("/jobs", content=chunks(6 << 20), headers={"content-type": "application/json"})
        assert r.status_code == 413 and "chunked" in r.json()["errors"][0]
        body = json.dumps({"scene": room(8, 8, spp=1)}).encode()
        small = c.post("/jobs", content=iter([body[:100], body[100:]]),
                       headers={"content-type": "application/json"})
        assert small.status_code == 202, small.text
        assert c.get("/health").status_code == 200


def test_warns_when_listening_beyond_loopback_without_tokens(tmp_path, caplog):
    from fastapi.testclient import TestClient

    from service.api.app import create_app
    settings = Settings(host="0.0.0.0", workers=1, prewarm=False, data_dir=tmp_path)
    with caplog.at_level("WARNING", logger="paintfarm"):
        with TestClient(create_app(settings)):  # runs the start-up; binds no port
            pass
    assert any("beyond loopback without tokens" in r.message for r in caplog.records)
    caplog.clear()
    with caplog.at_level("WARNING", logger="paintfarm"):
        with TestClient(create_app(settings.model_copy(update={"host": "127.0.0.1"}))):
            pass
    assert not caplog.records


def test_event_stream_matches_its_declared_schema(server):
    with server.client() as c:
        doc = c.get("/openapi.json").json()
        declared = doc["paths"]["/jobs/{job_id}/events"]["get"]["responses"]["200"]["content"][
            "text/event-stream"]["schema"]
        job = c.post("/jobs", json={"scene": room(64, 64, spp=200)}).json()
        events, event = [], {}
        with c.stream("GET", f"/jobs/{job['id']}/events") as stream:
            for line in stream.iter_lines():
                if line.startswith("event: "):
                    event = {"event": line[7:]}
                elif line.startswith("data: "):
                    events.append({**event, "data": line[6:]})
                    if event["event"] == "end":
                        break
    root = {"components": doc["components"]}
    for e in events:
        jsonschema.validate(e, {**declared, **root})
        jsonschema.validate(json.loads(e["data"]), {**declared["properties"]["data"]["contentSchema"], **root})
    assert [e["event"] for e in events][-1] == "end" and len(events) >= 2
