"""GET /events: the list-wide event stream the job list page follows."""
import json

import httpx

from tests.service.conftest import room
from tests.service.test_auth import bearer, token


def read_events(lines, until):
    """(event, data) pairs from an SSE response's lines until `until(event, data)` is true."""
    events, name = [], None
    for line in lines:
        if line.startswith("event: "):
            name = line[len("event: "):]
        elif line.startswith("data: "):
            events.append((name, json.loads(line[len("data: "):])))
            if until(*events[-1]):
                return events
    raise AssertionError(f"stream ended first: {events}")


def test_events_follow_every_job_until_deleted(server):
    with server.client() as c, c.stream("GET", "/events") as stream:
        assert stream.headers["content-type"].startswith("text/event-stream")
        # The stream is open (its first comment arrived) before the job exists.
        lines = stream.iter_lines()
        assert next(lines).startswith("retry:")
        job = c.post("/jobs", json={"scene": room(16, 16, spp=8), "name": "evented"}).json()
        events = read_events(lines, lambda e, d: e == "job" and d["id"] == job["id"]
                             and d["status"] == "done")
        mine = [d for e, d in events if e == "job" and d["id"] == job["id"]]
        assert mine[0]["name"] == "evented"
        assert [d["updated_at"] for d in mine] == sorted(d["updated_at"] for d in mine)
        fractions = [d["progress"]["fraction"] for d in mine]
        assert fractions == sorted(fractions) and fractions[-1] == 1.0
        # Compact: no growing lists in the list-wide stream.
        assert not {"convergence", "invalid_sample_records", "warnings"} & mine[-1].keys()

        assert c.delete(f"/jobs/{job['id']}").status_code == 204
        read_events(lines, lambda e, d: e == "deleted" and d == {"id": job["id"]})


def test_events_show_a_student_only_their_own_jobs(make_server):
    server = make_server(workers=1)
    alice, bob = (token(server.data_dir, "add", name, "--role", "student") for name in ("alice", "bob"))
    with httpx.Client(base_url=server.url, headers=bearer(bob), timeout=30) as c, \
            c.stream("GET", "/events") as stream:
        lines = stream.iter_lines()
        next(lines)
        theirs = c.post("/jobs", json={"scene": room(16, 16, spp=4)}, headers=bearer(alice)).json()
        mine = c.post("/jobs", json={"scene": room(16, 16, spp=4)}).json()
        events = read_events(lines, lambda e, d: d.get("id") == mine["id"] and d["status"] == "done")
        # Alice's job changed first and throughout, yet none of it reached Bob's stream.
        assert {d["id"] for _, d in events} == {mine["id"]} and theirs["id"] != mine["id"]
        assert all(d["owner"] == "bob" for _, d in events)
    assert httpx.get(f"{server.url}/events").status_code == 401
