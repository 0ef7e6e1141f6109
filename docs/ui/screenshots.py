"""Screenshots of the web pages for the README: a real server, a few jobs, headless Chromium.

    .venv/bin/python docs/ui/screenshots.py      # writes docs/ui/*.png (about a minute)

The batch page's screenshot needs the /batches API; without it that page is left out.
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from playwright.sync_api import sync_playwright  # noqa: E402

from tests.service.conftest import Server, room, wait_job  # noqa: E402

OUT = Path(__file__).resolve().parent
VIEWPORT = {"width": 1366, "height": 768}   # a laptop screen
STUDENTS = ["ada", "alan", "barbara", "edsger", "grace", "zoë", "linus", "margaret"]


def variant(i: int, width: int, height: int, spp: int) -> dict:
    """The room with its spheres moved about, as students' scenes differ."""
    scene = room(width, height, spp)
    for k, obj in enumerate(o for o in scene["objects"] if o["type"] == "sphere" and o["material"] != "lamp"):
        obj["center"][0] += 0.25 * ((i + k) % 3 - 1)
        obj["radius"] *= 0.8 + 0.1 * ((i * 7 + k) % 4)
    return scene


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        server = Server(Path(tmp) / "data", workers=2).start()
        try:
            shoot(server)
        finally:
            server.stop()


def shoot(server: Server) -> None:
    c = server.client()
    done = [c.post("/jobs", json={"scene": variant(i, 128, 96, 64), "name": f"room variant {i}"}).json()
            for i in range(3)]
    for j in done:
        wait_job(c, j["id"])
    canceled = c.post("/jobs", json={"scene": variant(4, 128, 96, 100_000), "name": "canceled room"}).json()
    wait_job(c, canceled["id"], check=lambda j: j["progress"]["passes_done"] >= 2)
    c.post(f"/jobs/{canceled['id']}/cancel")
    lecture = json.loads((ROOT / "tracer" / "scenes" / "smallpaint_lecture.json").read_text())
    lecture["render"].update(width=256, height=192, spp=4096)
    running = c.post("/jobs", json={"scene": lecture, "name": "the lecture's room, 4096 spp",
                                    "target_error": 0.001, "tile_size": 32}).json()
    wait_job(c, running["id"], check=lambda j: j["progress"]["passes_done"] >= 8)

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=["--no-sandbox"])
        page = browser.new_page(viewport=VIEWPORT, base_url=server.url)
        page.goto("/ui/")
        page.wait_for_selector("tbody tr img")
        time.sleep(1.5)
        page.screenshot(path=OUT / "jobs.png")

        page.goto(f"/ui/jobs/{running['id']}")
        page.wait_for_selector("#plot circle.point")
        page.fill("#exposure", "1")
        time.sleep(1.5)
        page.screenshot(path=OUT / "job.png", full_page=True)
        c.post(f"/jobs/{running['id']}/cancel")

        batch = None
        if c.get("/batches").status_code != 404:
            subs = [{"student": s, "scene": variant(i, 96, 72, 256)} for i, s in enumerate(STUDENTS)]
            subs.append({"student": "bobby", "scene": {**room(64, 48), "objects": [{"type": "cube"}]}})
            batch = c.post("/batches", json={"name": "Rendering 101, assignment 2",
                                             "submissions": subs}).json()

        page.goto("/ui/submit")
        scene = room(64, 48, spp=16)
        scene["objects"][2]["radius"] = -0.6
        page.fill("#scene", json.dumps(scene, indent=2))
        page.fill("#target_error", "0.01")
        page.click("#submit")
        page.wait_for_selector("#scene-errors li")
        page.locator("#scene-errors li code").first.click()
        page.screenshot(path=OUT / "submit.png")

        if batch:
            page.goto(f"/ui/batches/{batch['id']}")
            page.wait_for_selector("#grid .cell")
            deadline = time.time() + 90  # some students done, some still rendering
            while time.time() < deadline and c.get(f"/batches/{batch['id']}").json()["counts"]["done"] < 3:
                time.sleep(0.5)
            time.sleep(1.5)
            page.screenshot(path=OUT / "batch.png", full_page=True)
        browser.close()
    for j in c.get("/jobs").json():
        if j["status"] in ("queued", "running"):
            c.post(f"/jobs/{j['id']}/cancel")


if __name__ == "__main__":
    main()
