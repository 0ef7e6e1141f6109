"""Schemathesis against a live server: generated requests, every check that applies, zero failures.

Bounded (a few examples per operation, fixed seed) so the default run stays short. The jobs it
creates stay queued (PAINTFARM_MAX_RUNNING_JOBS=0): the test is about the API's contract, and
rendering thousands of generated scenes would only slow it down.

Not applied, and why:
  - positive_data_acceptance (ST202): some rules cannot be stated in JSON Schema, so a
    schema-valid request can still be refused with 422 naming the rule: a material name must be
    defined in `materials`, the camera's `up` must not be parallel to the view, a plane's normal
    must be non-zero, width x height must stay under the pixel limit, a cursor must be one the
    service gave out. The schema states each of these in its descriptions.
  - POST /jobs as multipart: generated text is almost never a scene, and generated files are
    never a zip of a scene's folder, so nearly every multipart example is refused (422, naming
    the field); the schema's example (a scene without files) is the accepted one, and the
    run's HAR shows both bodies were sent. What the file rules refuse (zip slip, bombs, caps)
    is tested with real uploads in test_job_files.
  - With tokens on, the coverage phase of POST /jobs: its ~5,400 cases (every boundary and
    wrong type of every scene field) are the body-validation cases the tokens-off run sends
    already, and the answers do not depend on the token; sent again, each also with the token
    left out (ignored_auth), they took half the file's time. POST /jobs keeps the examples,
    fuzzing and stateful phases there (ignored_auth on it included), and every other route
    keeps all four phases in both modes.
  - GET /jobs/{id}/events is left out of the run: a stream lasts as long as its job, and these
    jobs never start. GET /events (every job's changes) lasts as long as the client listens. test_contract checks its events against the declared schema on a job
    that finishes.
"""
import json
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from tests.service.test_auth import token

SCHEMATHESIS = Path(sys.executable).parent / "schemathesis"
NOT_APPLIED = ["positive_data_acceptance"]
EXAMPLES = 8
SEED = 11
#: Tokens on: POST /jobs without its coverage phase (the module's docstring says why).
TOKENS_ON_CONFIG = """\
[[operations]]
include-name = "POST /jobs"
phases.coverage.enabled = false
"""


@pytest.mark.parametrize("tokens", ["off", "on"])
def test_schemathesis_finds_no_contract_failures(make_server, tmp_path, tokens):
    """Both modes: tokens off (the loopback default) declares no security and needs none; tokens
    on declares it on every route and ignored_auth checks that each route enforces it."""
    server = make_server(workers=1, env={"PAINTFARM_MAX_RUNNING_JOBS": "0"})
    auth, config, har = [], [], []
    if tokens == "on":
        # The HAR of the run with tokens (1,000 requests; the other run's 6,400 cost a sixth
        # of its time to record): the bodies POST /jobs declares are the same in both modes.
        har = ["--report", "har", "--report-har-path", str(tmp_path / "run.har")]
        staff = token(server.data_dir, "add", "fuzz", "--role", "staff")
        auth = ["-H", f"Authorization: Bearer {staff}"]
        (tmp_path / "schemathesis.toml").write_text(TOKENS_ON_CONFIG)
        config = ["--config-file", str(tmp_path / "schemathesis.toml")]
    run = subprocess.run(
        [str(SCHEMATHESIS), *config, "run", f"{server.url}/openapi.json", "--checks", "all",
         "--exclude-checks", ",".join(NOT_APPLIED), "--exclude-path", "/jobs/{job_id}/events", "--exclude-path", "/events",
         *auth, "-n", str(EXAMPLES), "--seed", str(SEED),
         "-w", "1", "--request-timeout", "30", "--no-color", *har],
        capture_output=True, text=True, timeout=400, cwd=tmp_path)  # its .schemathesis cache
    out = run.stdout + run.stderr
    assert run.returncode == 0, out[-6000:]
    assert " passed" in out and "failed" not in out.split("SUMMARY")[-1], out[-3000:]
    if not har:
        return
    # Both bodies of POST /jobs were sent, and each was accepted at least once: JSON and
    # multipart (a scene with its files; the accepted one is the schema's example).
    sent = [(e["request"], e["response"]["status"])
            for e in json.loads((tmp_path / "run.har").read_text())["log"]["entries"]
            if e["request"]["method"] == "POST" and e["request"]["url"].endswith("/jobs")]
    kinds = {(next((h["value"].split(";")[0] for h in r["headers"]
                    if h["name"].lower() == "content-type"), None), status) for r, status in sent}
    assert {("application/json", 202), ("multipart/form-data", 202),
            ("multipart/form-data", 422)} <= kinds, kinds


def test_openapi_declares_security_only_when_tokens_are_on(make_server):
    server = make_server(workers=1, env={"PAINTFARM_MAX_RUNNING_JOBS": "0"})
    doc = httpx.get(f"{server.url}/openapi.json").json()
    assert "securitySchemes" not in doc.get("components", {})
    ops = [op for path in doc["paths"].values() for op in path.values()]
    assert ops and not any("security" in op or "401" in op["responses"] for op in ops)
    staff = token(server.data_dir, "add", "doc", "--role", "staff")
    doc = httpx.get(f"{server.url}/openapi.json", headers={"Authorization": f"Bearer {staff}"}).json()
    assert set(doc["components"]["securitySchemes"]) >= {"HTTPBearer"}
    secured = [op for path in doc["paths"].values() for op in path.values() if "security" in op]
    assert secured and all("401" in op["responses"] for op in secured)
    # Every route that declares security enforces it: without a token, 401.
    assert httpx.get(f"{server.url}/jobs").status_code == 401
