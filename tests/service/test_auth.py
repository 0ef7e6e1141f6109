"""Tokens, roles, ownership, quotas and the rate limit, against a real server."""
import contextlib
import io
import json

import httpx

from service import cli
from tests.service.conftest import room, wait_job


def token(data_dir, *args) -> str:
    """`paintfarm token ARGS --data-dir DATA_DIR`'s output, run in this process (the command's
    own main(): a process of its own cost ~0.8 s of CPU for its imports, 21 times a run;
    test_hotpath runs it as a process)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        cli.main(["token", *args, "--data-dir", str(data_dir)])
    return out.getvalue().strip()


def bearer(t: str) -> dict:
    return {"Authorization": f"Bearer {t}"}


def test_tokens_roles_and_ownership(make_server):
    server = make_server(workers=1)
    with server.client() as c:
        assert c.get("/health").json()["auth"] is False
        assert c.get("/jobs").status_code == 200  # no tokens yet: open, as the embedded run
        alice = token(server.data_dir, "add", "alice", "--role", "student")
        bob = token(server.data_dir, "add", "bob", "--role", "student")
        staff = token(server.data_dir, "add", "ta", "--role", "staff")
        assert alice.startswith("pf_") and len({alice, bob, staff}) == 3
        stored = (server.data_dir / "tokens.json").read_text()
        assert alice not in stored and "sha256" in stored  # only the hash is kept

        # On as soon as a token exists; /health stays open.
        h = c.get("/health")
        assert h.status_code == 200 and h.json()["auth"] is True
        for headers in ({}, bearer("pf_wrong")):
            r = c.get("/jobs", headers=headers)
            assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
            assert r.json()["detail"][0]["field"] == "authorization"

        job = c.post("/jobs", json={"scene": room(16, 16, spp=2)}, headers=bearer(alice)).json()
        assert job["owner"] == "alice"
        wait_job(httpx.Client(base_url=server.url, headers=bearer(alice)), job["id"])
        jid = job["id"]
        # Another student: 404 everywhere, as if the job did not exist.
        for method, path in [("GET", f"/jobs/{jid}"), ("POST", f"/jobs/{jid}/cancel"),
                             ("DELETE", f"/jobs/{jid}"), ("GET", f"/jobs/{jid}/image.png"),
                             ("GET", f"/jobs/{jid}/events")]:
            r = c.request(method, path, headers=bearer(bob))
            assert r.status_code == 404, (method, path, r.text)
            assert r.json()["errors"] == [f"path.job_id: no job {jid!r}"]  # as for any unknown id
        assert c.get("/jobs", headers=bearer(bob)).json() == []
        assert [j["id"] for j in c.get("/jobs", headers=bearer(alice)).json()] == [jid]
        # Staff see everything, and filter by owner.
        assert [j["id"] for j in c.get("/jobs", params={"owner": "alice"},
                                       headers=bearer(staff)).json()] == [jid]
        assert c.get("/jobs", params={"owner": "bob"}, headers=bearer(staff)).json() == []
        # Browsers: ?token= and the cookie work for GET (images, event streams), not for changes.
        assert c.get(f"/jobs/{jid}/image.png", params={"token": alice}).status_code == 200
        assert httpx.get(f"{server.url}/jobs/{jid}", cookies={"paintfarm_token": alice}).status_code == 200
        assert c.delete(f"/jobs/{jid}", params={"token": alice}).status_code == 401
        assert c.delete(f"/jobs/{jid}", headers=bearer(alice)).status_code == 204

        listed = token(server.data_dir, "list")
        assert "alice\tstudent" in listed and "ta\tstaff" in listed and alice not in listed
        token(server.data_dir, "revoke", "alice")
        assert c.get("/jobs", headers=bearer(alice)).status_code == 401
        assert c.get("/jobs", headers=bearer(bob)).status_code == 200


def test_quotas_and_rate_limit(make_server):
    server = make_server(workers=1, env={"PAINTFARM_STUDENT_MAX_ACTIVE_JOBS": "2",
                                         "PAINTFARM_STUDENT_MAX_PIXEL_SAMPLES": "100000"})
    alice = token(server.data_dir, "add", "alice", "--role", "student")
    staff = token(server.data_dir, "add", "ta", "--role", "staff")
    frugal = token(server.data_dir, "add", "frugal", "--role", "student",
                   "--core-seconds-per-day", "0.000001")
    hasty = token(server.data_dir, "add", "hasty", "--role", "student", "--requests-per-s",
                  "0.001", "--request-burst", "3")
    with server.client() as c:
        r = c.post("/jobs", json={"scene": room(48, 36, spp=100)}, headers=bearer(alice))
        assert r.status_code == 422 and "max_pixel_samples" in r.json()["errors"][0]
        long = {"scene": room(16, 16, spp=300)}  # 76800 pixel-samples: within the limit
        ids = [c.post("/jobs", json=long, headers=bearer(alice)).json()["id"] for _ in range(2)]
        r = c.post("/jobs", json=long, headers=bearer(alice))
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
        assert "max_active_jobs" in r.json()["errors"][0]
        # Staff have no quota; one job's end frees a slot.
        assert c.post("/jobs", json={"scene": room(48, 36, spp=100)},
                      headers=bearer(staff)).status_code == 202
        c.post(f"/jobs/{ids[0]}/cancel", headers=bearer(alice))
        wait_job(httpx.Client(base_url=server.url, headers=bearer(alice)), ids[0])
        assert c.post("/jobs", json=long, headers=bearer(alice)).status_code == 202

        # Core-seconds per day: the first job may run; once it has cost something, no more.
        first = c.post("/jobs", json={"scene": room(8, 8, spp=2)}, headers=bearer(frugal)).json()
        wait_job(httpx.Client(base_url=server.url, headers=bearer(frugal)), first["id"])
        r = c.post("/jobs", json={"scene": room(8, 8, spp=2)}, headers=bearer(frugal))
        assert r.status_code == 429 and "core_seconds_per_day" in r.json()["errors"][0]
        assert 80000 < int(r.headers["retry-after"]) <= 86400

        # Requests per second: a burst of 3, then 429 until the bucket refills.
        codes = [c.get("/jobs", headers=bearer(hasty)).status_code for _ in range(4)]
        assert codes == [200, 200, 200, 429]
        r = c.get("/jobs", headers=bearer(hasty))
        assert "requests_per_s" in r.json()["errors"][0] and int(r.headers["retry-after"]) >= 1
        assert c.get("/jobs", headers=bearer(alice)).status_code == 200  # others unaffected
        for j in c.get("/jobs", headers=bearer(staff)).json():
            c.post(f"/jobs/{j['id']}/cancel", headers=bearer(staff))


def test_a_students_flood_does_not_delay_another_student(make_server):
    """Fair share across owners: one student's six jobs get the pool's half, not six sevenths."""
    server = make_server(workers=2, env={"PAINTFARM_STUDENT_MAX_ACTIVE_JOBS": "10"})
    flood = token(server.data_dir, "add", "flood", "--role", "student")
    other = token(server.data_dir, "add", "other", "--role", "student")
    body = {"scene": room(64, 64, spp=96), "tile_size": 32}
    with server.client() as c:
        many = [c.post("/jobs", json=body, headers=bearer(flood)).json()["id"] for _ in range(6)]
        one = c.post("/jobs", json=body, headers=bearer(other)).json()["id"]
        done = wait_job(httpx.Client(base_url=server.url, headers=bearer(other)), one, timeout=300)
        assert done["status"] == "done"
        states = [c.get(f"/jobs/{j}", headers=bearer(flood)).json() for j in many]
        # The flood's jobs together got about as much work as the other student's one job, so
        # none of them is finished when it is.
        assert all(s["status"] == "running" for s in states), [s["status"] for s in states]
        flood_spp = sum(s["progress"]["spp_done"] for s in states)
        assert flood_spp < 3 * done["progress"]["spp_done"], flood_spp
        for j in many:
            c.post(f"/jobs/{j}/cancel", headers=bearer(flood))


def test_the_list_wide_event_stream_shows_a_student_only_its_own_jobs(make_server):
    server = make_server(workers=1)
    alice = token(server.data_dir, "add", "alice", "--role", "student")
    bob = token(server.data_dir, "add", "bob", "--role", "student")
    with server.client() as c, c.stream("GET", "/events", params={"token": alice}) as stream:
        lines = stream.iter_lines()
        assert next(lines).startswith("retry:")
        theirs = c.post("/jobs", json={"scene": room(8, 8, spp=1)}, headers=bearer(bob)).json()
        mine = c.post("/jobs", json={"scene": room(8, 8, spp=1)}, headers=bearer(alice)).json()
        seen = set()
        for line in lines:
            if line.startswith("data:"):
                seen.add(json.loads(line[5:])["id"])
                if mine["id"] in seen:
                    break
    assert mine["id"] in seen and theirs["id"] not in seen


def test_a_token_in_the_query_string_never_reaches_the_access_log(make_server):
    """The pages send ?token= on GET (an EventSource cannot set headers); uvicorn's access log
    writes each request's path with its query: the token's value must be masked there."""
    server = make_server(workers=1, log_level="info")
    secret = token(server.data_dir, "add", "ta", "--role", "staff")
    with server.client() as c:
        assert c.get("/jobs", params={"token": secret, "limit": 5}).status_code == 200
        assert c.get("/jobs", params={"limit": 5, "TOKEN": secret}).status_code in (200, 401)
        assert c.get("/health").status_code == 200  # a line after ours, so ours is flushed
    log = server.log.read_text()
    assert "GET /jobs?token=***&limit=5" in log, log[-2000:]  # the request is still logged
    assert secret not in log
    assert secret[3:20] not in log
