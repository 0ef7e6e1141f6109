"""POST /jobs's hot path: group-committed writes stay durable, the scene's warnings arrive off
the request path, and a job accepted with 202 survives a kill -9 of the service."""
from __future__ import annotations

import json
import sqlite3
import threading
from concurrent.futures import ThreadPoolExecutor

import subprocess
import sys

import httpx

from service.jobs.records import JobRecord
from service.jobs.store import Store
from tests.service.conftest import ROOT, room, wait_job

#: A scene the compile warns about: fixed Russian roulette with albedo above its limit.
WARNED = room(8, 8, spp=1, russian_roulette={"mode": "fixed", "start_depth": 5,
                                             "stop_probability": 0.1})
WARNED["materials"]["wall"]["albedo"] = [0.98, 0.98, 0.98]
#: Jobs stay queued: nothing renders, no kernel compiles, the test measures the request path.
QUEUE_ONLY = {"PAINTFARM_MAX_RUNNING_JOBS": "0"}


def _record(i: int) -> JobRecord:
    return JobRecord(id=f"job{i:04d}", name=f"n{i}", owner=None, priority=0, created_at=float(i),
                     updated_at=float(i), scene={}, tile_size=8, time_limit_s=None,
                     target_error=None, adaptive=None, spp_target=1, passes_total=1)


def test_concurrent_saves_are_grouped_into_fewer_commits_and_all_kept(tmp_path):
    store = Store(tmp_path)
    writers, each = 16, 25
    start = threading.Barrier(writers)

    def write(w: int) -> None:
        start.wait()
        for k in range(each):
            store.save(_record(w * each + k))

    with ThreadPoolExecutor(writers) as pool:
        list(pool.map(write, range(writers)))
    assert store.writes == writers * each
    # Writers that arrive while a commit is in flight share the next one (an fsync each).
    assert store.commits < store.writes, (store.commits, store.writes)
    store.close()
    again = Store(tmp_path)
    assert sorted(r.id for r in again.load_all()) == [f"job{i:04d}" for i in range(writers * each)]
    again.close()


def test_a_failing_write_fails_its_writer_alone(tmp_path):
    store = Store(tmp_path)
    gate = threading.Event()
    errors, done = [], []
    orig = store._commit

    def slow_first(group):  # hold the first commit so the others queue up behind it
        gate.wait(5)
        return orig(group)

    store._commit = slow_first

    def good(i: int) -> None:
        store.save(_record(i))
        done.append(i)

    def bad() -> None:
        try:
            store._write("INSERT INTO no_such_table VALUES (?)", (1,))
        except sqlite3.Error as err:
            errors.append(err)

    threads = [threading.Thread(target=good, args=(0,))]
    threads[0].start()
    while not store._committing:
        pass
    threads += [threading.Thread(target=good, args=(i,)) for i in range(1, 6)]
    threads.append(threading.Thread(target=bad))
    for t in threads[1:]:
        t.start()
    while len(store._queue) < 6:
        pass
    store._commit = orig
    gate.set()
    for t in threads:
        t.join()
    assert len(errors) == 1 and "no_such_table" in str(errors[0])
    assert sorted(done) == list(range(6))
    assert sorted(r.id for r in store.load_all()) == [f"job{i:04d}" for i in range(6)]
    store.close()


def test_warnings_reach_a_queued_job_and_survive_a_restart(make_server, tmp_path):
    server = make_server(env=QUEUE_ONLY)
    with server.client() as c:
        calm = c.post("/jobs", json={"scene": room(8, 8, spp=1)})
        warned = c.post("/jobs", json={"scene": WARNED})
        assert calm.status_code == warned.status_code == 202
        seen = wait_job(c, warned.json()["id"], check=lambda v: v["warnings"], timeout=60)
        assert seen["status"] == "queued"  # from the warnings thread, not a render's compile
        assert len(seen["warnings"]) == 1 and "infinite variance" in seen["warnings"][0]
        # Checked in order: the calm scene, sent first, was checked before and has none.
        assert c.get(f"/jobs/{calm.json()['id']}").json()["warnings"] == []
        # The same scene again: its warnings from the cache, the same text.
        again = c.post("/jobs", json={"scene": WARNED}).json()
        assert wait_job(c, again["id"], check=lambda v: v["warnings"],
                        timeout=60)["warnings"] == seen["warnings"]
    server.kill9()
    server.start()
    with server.client() as c:
        assert c.get(f"/jobs/{seen['id']}").json()["warnings"] == seen["warnings"]


def test_every_job_answered_202_survives_a_kill9_mid_burst(make_server):
    """Group commit answers each POST only after the commit that holds it: a burst of
    concurrent POSTs cut short by kill -9 loses none that was answered 202."""
    server = make_server(env=QUEUE_ONLY)
    body = {"scene": room(8, 8, spp=1)}
    accepted, lock = [], threading.Lock()
    enough = threading.Event()

    def poster() -> None:
        with httpx.Client(base_url=server.url, timeout=10) as c:
            while True:
                try:
                    r = c.post("/jobs", json=body)
                except httpx.HTTPError:
                    return  # the service is gone
                if r.status_code == 202:
                    with lock:
                        accepted.append(r.json()["id"])
                        if len(accepted) >= 150:
                            enough.set()

    threads = [threading.Thread(target=poster) for _ in range(12)]
    for t in threads:
        t.start()
    assert enough.wait(120), f"only {len(accepted)} jobs accepted"
    server.kill9()  # mid-burst: a dozen POSTs are in flight
    for t in threads:
        t.join()
    with lock:
        answered = list(accepted)
    server.start()
    with server.client() as c:
        missing = [j for j in answered if c.get(f"/jobs/{j}").status_code != 200]
    assert not missing, f"{len(missing)} of {len(answered)} accepted jobs lost: {missing[:5]}"


def test_quota_admission_still_counts_jobs_whose_commit_is_in_flight(make_server):
    """Concurrent POSTs by one student: no more than max_active_jobs are accepted, though
    their commits are grouped (the count and the table entry are one step)."""
    n = 3
    server = make_server(env={**QUEUE_ONLY, "PAINTFARM_STUDENT_MAX_ACTIVE_JOBS": str(n),
                              "PAINTFARM_STUDENT_REQUESTS_PER_S": "1000",
                              "PAINTFARM_STUDENT_REQUEST_BURST": "1000"})
    token = subprocess.run([sys.executable, "-m", "service.cli", "token", "add", "student",
                            "--role", "student", "--data-dir", str(server.data_dir)], cwd=ROOT,
                           check=True, capture_output=True, text=True).stdout.strip()
    headers = {"Authorization": f"Bearer {token}"}
    start = threading.Barrier(16)

    def post(_) -> int:
        with httpx.Client(base_url=server.url, timeout=30, headers=headers) as c:
            start.wait()
            return c.post("/jobs", json={"scene": room(8, 8, spp=1)}).status_code

    with ThreadPoolExecutor(16) as pool:
        codes = list(pool.map(post, range(16)))
    assert codes.count(202) == n and codes.count(429) == 16 - n, codes


def test_full_collections_freeze_their_survivors_and_new_cycles_are_still_collected():
    """service.api.runtime: after a full collection what survived is frozen (the next one walks only
    newer objects); garbage cycles made later are still reclaimed. In a process of its own, so
    this test process's collector is left as it is."""
    code = """
import gc
from service.api import runtime
runtime.install()
kept = [[i] for i in range(50_000)]
gc.collect()
assert gc.get_freeze_count() >= 50_000, gc.get_freeze_count()
class Node:
    pass
for _ in range(100):
    a, b = Node(), Node()
    a.other, b.other = b, a
del a, b
assert gc.collect() >= 200
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    assert "leaked" not in out.stderr  # extension modules' exit checks see everything freed


def test_a_queued_job_holds_few_objects_for_the_collector(tmp_path):
    """What a full collection walks grows with the jobs queued (service.api.runtime): a queued
    job's scene is one string (SceneText) and its model is made when it starts, so each job
    adds a few container objects, not the ~130 of a scene's dicts, lists and models."""
    import gc

    from fastapi.testclient import TestClient

    from service.api.app import create_app
    from service.config import Settings

    settings = Settings(workers=1, prewarm=False, max_running_jobs=0, data_dir=tmp_path)
    body = {"scene": room(8, 8, spp=1)}
    with TestClient(create_app(settings)) as c:
        for _ in range(20):  # the route's, the store's and the warnings cache's first objects
            assert c.post("/jobs", json=body).status_code == 202
        gc.collect()
        before = len(gc.get_objects())
        n = 200
        ids = [c.post("/jobs", json=body).json()["id"] for _ in range(n)]
        gc.collect()
        per_job = (len(gc.get_objects()) - before) / n
        assert per_job < 25, per_job
        # The scene is all there: what GET scene.json answers is the validated scene.
        scene = c.get(f"/jobs/{ids[-1]}/scene.json").json()
        assert scene["render"]["width"] == 8 and len(scene["objects"]) == len(body["scene"]["objects"])
        assert c.get(f"/jobs/{ids[-1]}").json()["status"] == "queued"


def test_a_record_keeps_its_scene_text_verbatim_through_the_store(tmp_path):
    from service.jobs.records import SceneText
    from tracer import Scene, parse_scene

    scene = parse_scene(room(8, 8, spp=1))
    record = _record(1).model_copy(update={"scene": SceneText(scene.model_dump_json())})
    assert json.loads(record.to_json()) == json.loads(record.model_dump_json())
    assert record.model_dump()["scene"] == scene.model_dump(mode="json")
    store = Store(tmp_path)
    store.save(record)
    store.close()
    again = Store(tmp_path)
    (loaded,) = again.load_all()
    again.close()
    assert loaded.scene.as_dict() == scene.model_dump(mode="json")
    assert Scene.model_validate(loaded.scene.as_dict()) == scene
