"""GET /events: the list-wide event stream the job list page follows."""
import json

from tests.service.conftest import room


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
