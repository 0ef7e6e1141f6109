"""Regrades without rendering: `paintfarm regrade` with the same assignment (bit-identical), new
thresholds (a table of moved scores), a new reference; POST /batches/{id}/regrade."""
import csv
import json
import os
import shutil

from service.course.report import read_csv
from tests.service.conftest import ROOT, room
from tests.service.test_batches import paintfarm, wait_batch

COURSE = ROOT / "examples" / "course"
EXAMPLE = ROOT / "examples" / "assignment.toml"


def snapshot(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_cli_regrade(tmp_path):
    sub = tmp_path / "in"
    sub.mkdir()
    for name in ("ada.json", "jo.json", "eve.json"):
        shutil.copy(COURSE / name, sub / name)
    a = tmp_path / "a.toml"
    a.write_text(EXAMPLE.read_text().replace('scene = "course/ada.json"',
                                             f'scene = "{COURSE / "ada.json"}"'))
    out = tmp_path / "out"
    env = {**os.environ, "PAINTFARM_BATCH_REFERENCE_SPP": "64"}
    paintfarm("batch", str(sub), "-o", str(out), "--assignment", str(a), "--workers", "2",
              "--quiet", env=env)
    before = snapshot(out)
    same = paintfarm("regrade", str(out), "--assignment", str(a))
    assert "regrade: 0 scores moved" in same.stdout
    after = snapshot(out)
    for name, content in before.items():
        if name.startswith(("ada/", "jo/", "eve/")) or name == "report.csv":
            assert after[name] == content, f"{name} changed in a regrade that changed nothing"
    # Stricter thresholds: the FLIP test's points go; nothing is rendered again.
    old = {r["student"]: float(r["score"]) for r in read_csv(out / "report.csv")}
    strict = tmp_path / "strict.toml"
    strict.write_text(a.read_text().replace("full_at = 0.05, zero_at = 0.5",
                                            "full_at = 0.0001, zero_at = 0.0002"))
    moved = paintfarm("regrade", str(out), "--assignment", str(strict))
    assert "regrade: 2 scores moved" in moved.stdout
    new = {r["student"]: float(r["score"]) for r in read_csv(out / "report.csv")}
    table = {r["student"]: r for r in csv.DictReader(open(out / "moved.csv", encoding="utf-8"))}
    assert set(table) == {"ada", "jo"}
    for s in ("ada", "jo"):
        assert float(table[s]["old_score"]) == old[s] and float(table[s]["new_score"]) == new[s]
        assert new[s] < old[s] and abs(float(table[s]["change"]) - (new[s] - old[s])) < 1e-6
    for s in ("ada", "jo"):
        assert snapshot(out)[f"{s}/image.exr"] == before[f"{s}/image.exr"]   # not rendered again
    # A new reference: jo's own image, so jo matches it exactly.
    paintfarm("regrade", str(out), "--assignment", str(a), "--reference", str(out / "jo" / "image.exr"))
    rows = {r["student"]: r for r in read_csv(out / "report.csv")}
    assert float(rows["jo"]["flip"]) == 0.0 and float(rows["ada"]["flip"]) > 0
    jo = {t["name"]: t for t in json.loads((out / "jo" / "results.json").read_text())["tests"]}
    assert jo["close to the reference room"]["score"] == 4


def test_service_regrade(server):
    assignment = {"tests": [{"name": "valid", "points": 1, "rule": {"kind": "valid_scene"}}]}
    with server.client() as c:
        r = c.post("/batches", json={"submissions": [{"student": "a", "scene": room(16, 16, spp=2)},
                                                     {"student": "b", "scene": {"objects": 1}}],
                                     "assignment": assignment})
        b = wait_batch(c, r.json()["id"])
        bad = c.post(f"/batches/{b['id']}/regrade", json={"assignment": {"tests": []}})
        assert bad.status_code == 422 and bad.json()["detail"][0]["field"] == "assignment.tests"
        assignment["tests"][0]["points"] = 5
        done = c.post(f"/batches/{b['id']}/regrade", json={"assignment": assignment})
        assert done.status_code == 200, done.text
        body = done.json()
        assert body["moved"] == [{"student": "a", "old_score": 1.0, "new_score": 5.0, "change": 4.0}]
        rows = {s["student"]: s for s in body["batch"]["submissions"]}
        assert rows["a"]["score"] == 5 and rows["b"]["score"] == 0
        assert c.get(f"/batches/{b['id']}").json()["submissions"][0]["max_score"] == 5
        assert c.post("/batches/nope/regrade", json={"assignment": assignment}).status_code == 404
