"""The web pages in a real browser (Playwright driving Debian's Chromium) against a real server."""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import httpx
import pytest

from tests.service.conftest import room, wait_job
from tests.service.test_auth import bearer, token

sync_api = pytest.importorskip("playwright.sync_api", reason="the test extra installs playwright")
expect = sync_api.expect

#: Debian's Chromium (apt-get install chromium; .ci/run installs it). Never `playwright install`:
#: it downloads a browser build, which these machines cannot.
CHROMIUM = os.environ.get("PAINTFARM_CHROMIUM", "/usr/bin/chromium")
#: A laptop screen.
VIEWPORT = {"width": 1366, "height": 768}
#: How long a tiny job may take on 2 busy cores (on an empty kernel cache, its compile included).
JOB_TIMEOUT_MS = 120_000
#: How long the cancel test holds back the cancel's answer: time for the job to stop and its
#: end event to reach the page first.
CANCEL_ANSWER_DELAY_S = 3.0

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(),
                                reason=f"needs Chromium at {CHROMIUM} (apt-get install chromium)")

#: Installed in every page before its scripts: records each value a progress bar shows.
RECORD_PROGRESS = """
window.__progress = [];
new MutationObserver((changes) => {
  for (const c of changes) {
    if (c.target.id === "progress") window.__progress.push(Number(c.target.getAttribute("aria-valuenow")));
  }
}).observe(document, {subtree: true, attributes: true, attributeFilter: ["aria-valuenow"]});
"""


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture
def page(browser, server):
    context = browser.new_context(viewport=VIEWPORT, base_url=server.url)
    context.add_init_script(RECORD_PROGRESS)
    pg = context.new_page()
    errors, outside = [], []
    pg.on("pageerror", lambda err: errors.append(str(err)))
    # No request may leave the service (fonts, CDNs): the pages are self-contained.
    pg.on("request", lambda r: outside.append(r.url) if not r.url.startswith((server.url, "data:")) else None)
    yield pg
    context.close()
    assert errors == [], f"JavaScript errors: {errors}"
    assert outside == [], f"requests outside the service: {outside}"


def image_mean(pg, selector: str) -> float:
    """Mean 8-bit value of an <img> as the page shows it (drawn into a canvas)."""
    return pg.eval_on_selector(selector, """img => {
        const c = document.createElement("canvas");
        c.width = img.naturalWidth; c.height = img.naturalHeight;
        const ctx = c.getContext("2d"); ctx.drawImage(img, 0, 0);
        const d = ctx.getImageData(0, 0, c.width, c.height).data;
        let s = 0; for (let i = 0; i < d.length; i += 4) s += d[i] + d[i + 1] + d[i + 2];
        return s / (3 * c.width * c.height);
    }""")


def test_submit_watch_it_converge_and_finish(server, page):
    page.goto("/ui/submit")
    page.fill("#scene", json.dumps(room(32, 32, spp=1024), indent=2))
    page.fill("#name", "ui room")
    page.click("#submit")
    page.wait_for_url("**/ui/jobs/*")
    job_id = page.url.rsplit("/", 1)[1]
    expect(page.locator("#title")).to_have_text("ui room")

    # The image appears after the first pass, at the scene's size (on an empty kernel cache the
    # first pass waits for the room's compile).
    image = page.locator("#image")
    expect(image).to_be_visible(timeout=JOB_TIMEOUT_MS)
    page.wait_for_function("document.getElementById('image').naturalWidth === 32",
                           timeout=JOB_TIMEOUT_MS)

    expect(page.locator("#status .badge")).to_have_text("done", timeout=JOB_TIMEOUT_MS)
    expect(page.locator("#stats")).to_contain_text("spp (reached the requested samples per pixel)")
    expect(page.locator("#stats")).to_contain_text("uniform")  # a plain spp job is not adaptive
    expect(page.locator("#cancel")).to_be_hidden()

    # The bar moved: values strictly between 0 and 1 on the way, never backwards, 1 at the end.
    seen = page.evaluate("window.__progress")
    assert seen == sorted(seen), seen
    assert len({v for v in seen if 0 < v < 1}) >= 2, seen
    assert seen[-1] == 1.0

    with server.client() as c:
        job = c.get(f"/jobs/{job_id}").json()
        points = c.get(f"/jobs/{job_id}/convergence.json").json()
    assert job["status"] == "done" and job["name"] == "ui room"
    # One plotted point per convergence point that has an estimate (the first pass has none).
    plotted = [p for p in points if p["relmse"] and p["elapsed_s"] > 0]
    expect(page.locator("#plot circle.point")).to_have_count(len(plotted))
    # The image shown is the final pass's.
    page.wait_for_function(f"document.getElementById('image').dataset.passes === "
                           f"'{job['progress']['passes_done']}'")

    # Exposure: +2 stops shows a brighter picture of the same job.
    before = image_mean(page, "#image")
    page.fill("#exposure", "2")
    page.wait_for_function("document.getElementById('image').dataset.exposure === '2'")
    assert image_mean(page, "#image") > before * 1.5
    expect(page.locator("#exposure-value")).to_have_text("+2 EV")
    for link, path in [("#dl-exr", "image.exr"), ("#dl-png", "image.png?exposure=2"),
                       ("#dl-csv", "convergence.csv"), ("#dl-scene", "scene.json")]:
        assert page.get_attribute(link, "href") == f"/jobs/{job_id}/{path}"
    page.click("#exposure-reset")

    # The denoised preview is marked as such while shown; the downloads stay the raw film.
    if job["links"].get("image_denoised_png"):
        page.check("#denoise")
        page.wait_for_function("document.getElementById('image').dataset.denoised === 'true'")
        assert "/denoised.png?" in page.get_attribute("#image", "src")
        expect(page.locator("#denoised-mark")).to_be_visible()
        assert page.get_attribute("#dl-exr", "href") == f"/jobs/{job_id}/image.exr"
        page.uncheck("#denoise")
        expect(page.locator("#denoised-mark")).to_be_hidden()


def test_invalid_scene_shows_field_errors_and_keeps_the_editor(server, page):
    page.goto("/ui/submit")
    scene = room(32, 32, spp=4)
    scene["objects"][0]["radius"] = -1
    text = json.dumps(scene, indent=2)
    page.fill("#scene", text)

    # A job field: its error appears beside that field.
    page.fill("#time_limit_s", "-5")
    page.click("#submit")
    field_error = page.locator('.field[data-field="time_limit_s"] .field-error')
    expect(field_error).to_contain_text("greater than 0")
    expect(page.locator("#scene-errors li")).to_have_count(0)

    # A scene field: the error names its path under the editor; clicking it selects the field.
    page.fill("#time_limit_s", "")
    page.click("#submit")
    item = page.locator('#scene-errors li[data-field="scene.objects[0].radius"]')
    expect(item).to_contain_text("must be > 0")
    expect(field_error).to_have_text("")
    assert page.input_value("#scene") == text and page.url.endswith("/ui/submit")
    item.locator("code").click()
    selected = page.evaluate("(() => { const t = document.getElementById('scene');"
                             " return t.value.slice(t.selectionStart, t.selectionEnd); })()")
    assert selected == '"radius": -1'

    # The form's spp goes into the scene: its error shows beside the spp field.
    page.fill("#spp", "0")
    page.click("#submit")
    expect(page.locator('.field[data-field="scene.render.spp"] .field-error')).to_contain_text("1")
    page.fill("#spp", "")

    # Not JSON at all: said at once, nothing sent, nothing lost; a reload keeps the editor.
    posts = []
    page.on("request", lambda r: posts.append(r.url) if r.method == "POST" else None)
    page.fill("#scene", text + "}")
    page.click("#submit")
    expect(page.locator('#scene-errors li[data-field="scene"]')).to_contain_text("not valid JSON")
    assert posts == []
    page.reload()
    assert page.input_value("#scene") == text + "}"


def test_cancel_from_the_job_page(server, page):
    """The cancel's answer (the job still running: cancelling takes effect a moment later) is
    held back until after the job's end event, as a loaded server can make it: the page keeps
    the newer view, though the end event has closed its stream."""
    answered = []

    def late_answer(route):
        answer = route.fetch()
        time.sleep(CANCEL_ANSWER_DELAY_S)
        route.fulfill(response=answer)
        answered.append(answer.json()["status"])

    page.route("**/cancel", late_answer)
    with server.client() as c:
        job = c.post("/jobs", json={"scene": room(96, 96, spp=100_000), "name": "long"}).json()
        page.goto(f"/ui/jobs/{job['id']}")
        expect(page.locator("#status .badge")).to_have_text("running", timeout=JOB_TIMEOUT_MS)
        expect(page.locator("#image")).to_be_visible(timeout=JOB_TIMEOUT_MS)
        page.click("#cancel")
        expect(page.locator("#status .badge")).to_have_text("canceled", timeout=JOB_TIMEOUT_MS)
        while not answered:
            page.wait_for_timeout(50)
        page.wait_for_timeout(500)  # the held-back answer, "running", reaches the page
        assert answered == ["running"]
        assert page.inner_text("#status .badge") == "canceled"
        expect(page.locator("#stats")).to_contain_text("canceled")
        expect(page.locator("#cancel")).to_be_hidden()
        assert c.get(f"/jobs/{job['id']}").json()["stop_reason"] == "canceled"


def test_job_page_shows_the_scene_warnings(server, page):
    scene = room(16, 16, spp=4, russian_roulette={"mode": "fixed", "start_depth": 5,
                                                  "stop_probability": 0.1})
    scene["materials"]["wall"]["albedo"] = [0.98, 0.98, 0.98]
    with server.client() as c:
        job = c.post("/jobs", json={"scene": scene}).json()
        # Found off the request path: in the view a moment after the 202.
        job = wait_job(c, job["id"], check=lambda v: v["warnings"])
        assert job["warnings"]
        page.goto(f"/ui/jobs/{job['id']}")
        expect(page.locator("#status .badge")).to_have_text("done", timeout=JOB_TIMEOUT_MS)
        expect(page.locator("#warnings li")).to_have_count(len(job["warnings"]))
        expect(page.locator("#warnings")).to_contain_text("infinite variance")
        expect(page.locator("#invalid-panel")).to_be_hidden()  # no invalid samples here


def test_job_list_updates_live(server, page):
    page.goto("/ui/")
    expect(page.locator("#live")).to_have_attribute("data-state", "on")
    with server.client() as c:
        # Created after the page loaded: it can only arrive over the event stream.
        job = c.post("/jobs", json={"scene": room(32, 24, spp=64), "name": "listed"}).json()
        row = page.locator(f'tr[data-id="{job["id"]}"]')
        expect(row).to_contain_text("listed")
        expect(row.locator(".badge")).to_have_text("done", timeout=JOB_TIMEOUT_MS)
        expect(row).to_contain_text("64 / 64")
        page.wait_for_function(f"""(() => {{ const i = document.querySelector('tr[data-id="{job["id"]}"] img');
                                   return i && i.complete && i.naturalWidth === 32; }})()""")
        # Newest first.
        assert page.locator("tbody tr").first.get_attribute("data-id") == job["id"]

        page.select_option("#status-filter", "running")
        expect(row).to_have_count(0)
        page.select_option("#status-filter", "done")
        expect(row).to_have_count(1)
        assert "status=done" in page.url

        c.delete(f"/jobs/{job['id']}")
        expect(row).to_have_count(0)


def test_batch_page_shows_one_cell_per_submission(server, page):
    students = {"ada": room(32, 24, spp=16), "grace": room(24, 24, spp=16),
                "zoë": room(16, 16, spp=16), "broken": {**room(16, 16), "objects": [{"type": "cube"}]}}
    with server.client() as c:
        r = c.post("/batches", json={"name": "ui class", "submissions": [
            {"student": s, "scene": scene} for s, scene in students.items()]})
        assert r.status_code == 202, r.text
        batch_id = r.json()["id"]
        page.goto(f"/ui/batches/{batch_id}")
        expect(page.locator("#title")).to_have_text("ui class")
        cells = page.locator("#grid .cell")
        expect(cells).to_have_count(len(students))
        expect(page.locator('.cell[data-student="broken"] .badge')).to_have_text("invalid")
        for s in students.keys() - {"broken"}:
            expect(page.locator(f'.cell[data-student="{s}"] .badge')).to_have_text(
                "done", timeout=JOB_TIMEOUT_MS)
        batch = c.get(f"/batches/{batch_id}").json()
        for row in batch["submissions"]:
            cell = page.locator(f'.cell[data-student="{row["student"]}"]')
            if row["job_id"]:
                assert cell.get_attribute("href") == f"/ui/jobs/{row['job_id']}"
                page.wait_for_function(f"""(() => {{ const i = document.querySelector(
                    '.cell[data-student="{row["student"]}"] img');
                    return i && i.complete && i.naturalWidth === {row["width"]}; }})()""")

    # The report: one row per submission, sortable, filterable.
    rows = page.locator("#report tbody tr")
    expect(rows).to_have_count(len(students))
    page.click('#report th[data-key="student"]')  # sorted by student already: now descending
    names = [rows.nth(i).get_attribute("data-student") for i in range(len(students))]
    assert names == sorted(students, reverse=True)
    page.select_option("#row-filter", "problems")
    expect(rows).to_have_count(1)
    expect(rows.first).to_contain_text("broken")
    assert page.get_attribute("#dl-zip", "href") == f"/batches/{batch_id}/results.zip"

    page.click('.cell[data-student="ada"]')
    page.wait_for_url("**/ui/jobs/*")
    expect(page.locator("#status .badge")).to_have_text("done")

    # The list of batches links to it.
    page.goto("/ui/batches")
    link = page.locator(f'tr[data-id="{batch_id}"] a')
    expect(link).to_have_text("ui class")
    assert link.get_attribute("href") == f"/ui/batches/{batch_id}"


def test_pages_with_tokens(make_server, browser):
    server = make_server(workers=1)
    alice, bob = (token(server.data_dir, "add", name, "--role", "student") for name in ("alice", "bob"))
    with httpx.Client(base_url=server.url, timeout=30) as c:
        hers = c.post("/jobs", json={"scene": room(16, 16, spp=4), "name": "hers"},
                      headers=bearer(alice)).json()
        context = browser.new_context(viewport=VIEWPORT, base_url=server.url)
        page = context.new_page()
        errors = []
        page.on("pageerror", lambda err: errors.append(str(err)))
        # No token yet: the page asks for one (401), then keeps it in this browser.
        page.goto("/ui/")
        page.fill("#token-input", bob)
        page.click("#token-form button")
        expect(page.locator("#live")).to_have_attribute("data-state", "on")
        expect(page.locator("#forget-token")).to_be_visible()
        # Bob's own job arrives live (the event stream takes the token as a cookie) with its
        # thumbnail; Alice's, older, never shows.
        his = c.post("/jobs", json={"scene": room(16, 16, spp=4), "name": "his"},
                     headers=bearer(bob)).json()
        row = page.locator(f'tr[data-id="{his["id"]}"]')
        expect(row.locator(".badge")).to_have_text("done", timeout=JOB_TIMEOUT_MS)
        expect(row).to_contain_text("bob")  # the owner column shows once owners exist
        page.wait_for_function(f"""(() => {{ const i = document.querySelector('tr[data-id="{his["id"]}"] img');
                                   return i && i.complete && i.naturalWidth === 16; }})()""")
        expect(page.locator(f'tr[data-id="{hers["id"]}"]')).to_have_count(0)
        assert page.locator("tbody tr").count() == 1
        # A change (POST) carries the token as a Bearer header.
        page.goto("/ui/submit")
        page.fill("#scene", json.dumps(room(16, 16, spp=4)))
        page.fill("#name", "submitted by bob")
        page.click("#submit")
        page.wait_for_url("**/ui/jobs/*")
        expect(page.locator("#status .badge")).to_have_text("done", timeout=JOB_TIMEOUT_MS)
        job_id = page.url.rsplit("/", 1)[1]
        assert c.get(f"/jobs/{job_id}", headers=bearer(bob)).json()["owner"] == "bob"
        # Another student's job page is a 404, as for any unknown id.
        page.goto(f"/ui/jobs/{hers['id']}")
        expect(page.locator("#job-error")).to_contain_text("no job")
        page.click("#forget-token")
        expect(page.locator("#token-form")).to_be_visible()
        context.close()
        assert errors == []


def _submit_and_wait_done(page, server) -> dict:
    """Press the submit page's button, wait on the job page for done, return the job's record."""
    page.click("#submit")
    page.wait_for_url("**/ui/jobs/*")
    expect(page.locator("#status .badge")).to_have_text("done", timeout=JOB_TIMEOUT_MS)
    with server.client() as c:
        return c.get(f"/jobs/{page.url.rsplit('/', 1)[1]}").json()


def test_submit_a_folder_and_a_zip_with_their_files(server, page, tmp_path):
    """A textured scene (an OBJ with vt, a PNG on it and on a plane) picked as a folder, then
    as a zip, goes up as multipart and renders; the job keeps the files it came with."""
    from tests.service.test_job_files import NORA, folder_zip, sha, textured_folder
    folder = textured_folder(tmp_path / "nora", size=16, spp=2)
    page.goto("/ui/submit")
    page.set_input_files("#folder", str(folder))
    expect(page.locator("#files")).to_contain_text("wood.png")
    expect(page.locator("#files")).to_contain_text("crate.obj")
    assert json.loads(page.input_value("#scene"))["objects"][9]["file"] == "crate.obj"
    page.fill("#name", "ui folder")
    page.fill("#spp", "3")
    job = _submit_and_wait_done(page, server)
    assert job["name"] == "ui folder" and job["progress"]["spp_target"] == 3
    assert job["files"]["wood.png"] == sha((NORA / "wood.png").read_bytes())
    # The job page lists the files it keeps, with their hashes.
    expect(page.locator("#files-panel")).to_be_visible()
    expect(page.locator("#files")).to_contain_text("crate.obj")
    expect(page.locator("#files")).to_contain_text(job["files"]["wood.png"][:12])

    (tmp_path / "nora.zip").write_bytes(folder_zip(folder))
    page.goto("/ui/submit")
    page.fill("#spp", "")
    page.set_input_files("#archive", str(tmp_path / "nora.zip"))
    expect(page.locator("#files")).to_contain_text("nora.zip")
    page.fill("#name", "ui zip")
    job = _submit_and_wait_done(page, server)
    assert job["name"] == "ui zip" and job["progress"]["spp_target"] == 2
    assert set(job["files"]) == {"scene.json", "wood.png", "crate.obj"}
