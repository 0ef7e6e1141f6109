"""A scene posted with its files (multipart POST /jobs), against a real server over real HTTP:
the same bits as `paintfarm render` of the same folder, the upload rules batches keep, and the
files kept with the job through a restart.

The scene is examples/course/nora (an OBJ with vt and a PNG texture on a checkerboard floor)
with the back wall wearing the texture too (image texture on a plane): the same feature set as
nora itself, whose kernel the batch tests compile already.
"""
from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.helpers import zip_bytes
from tests.service.conftest import ROOT, Server, wait_job
from tracer import read_image

NORA = ROOT / "examples" / "course" / "nora"
#: Caps small enough to break with little data (the defaults are in service/config.py).
CAPS = {"PAINTFARM_JOB_MAX_FILES": "6", "PAINTFARM_JOB_MAX_FILE_BYTES": str(2 << 20),
        "PAINTFARM_JOB_MAX_TOTAL_BYTES": str(3 << 20), "PAINTFARM_JOB_MAX_UPLOAD_BYTES": str(4 << 20)}


def textured_folder(dest: Path, size=24, spp=4, extra: dict | None = None) -> Path:
    """nora's folder, small, with the back wall textured (the plane's uv, the OBJ's vt)."""
    dest.mkdir(parents=True)
    for name in ("crate.obj", "wood.png"):
        shutil.copy(NORA / name, dest / name)
    scene = json.loads((NORA / "scene.json").read_text())
    scene["objects"][3]["material"] = "wood"
    scene["render"].update(width=size, height=size, spp=spp)
    (dest / "scene.json").write_text(json.dumps(scene, indent=1))
    for name, data in (extra or {}).items():
        (dest / name).write_bytes(data)
    return dest


def cli_render(folder: Path, out: Path) -> np.ndarray:
    subprocess.run([sys.executable, "-m", "service.cli", "render", str(folder / "scene.json"),
                    "--workers", "2", "--quiet", "-o", str(out)], cwd=ROOT, check=True,
                   capture_output=True, timeout=300)
    return read_image(out)


def post_files(client: httpx.Client, folder: Path, names=None, **form):
    names = names or [p.name for p in folder.iterdir() if p.name != "scene.json"]
    files = [("scene", ("scene.json", (folder / "scene.json").read_bytes(), "application/json"))]
    files += [("files", (n, (folder / n).read_bytes(), "application/octet-stream")) for n in names]
    return client.post("/jobs", files=files, data=form)


zip_of = zip_bytes


def folder_zip(folder: Path, top: str | None = "nora") -> bytes:
    return zip_of({(f"{top}/" if top else "") + p.name: p.read_bytes()
                   for p in sorted(folder.iterdir())})


def post_zip(client: httpx.Client, data: bytes, **form):
    return client.post("/jobs", files={"archive": ("scene.zip", data, "application/zip")},
                       data=form)


def image(client: httpx.Client, job_id: str, tmp_path: Path) -> np.ndarray:
    r = client.get(f"/jobs/{job_id}/image.exr")
    assert r.status_code == 200, r.text
    path = tmp_path / f"{job_id}.exr"
    path.write_bytes(r.content)
    return read_image(path)


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@pytest.fixture(scope="module")
def capped(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("files") / "data", env=CAPS).start()
    yield s
    s.stop()


def test_files_and_zip_render_the_bits_of_the_command_line(capped, tmp_path):
    folder = textured_folder(tmp_path / "nora", extra={"notes.txt": b"not part of the scene"})
    expected = cli_render(folder, tmp_path / "cli.exr")
    with capped.client() as c:
        as_files = post_files(c, folder, name="as files", priority="3")
        assert as_files.status_code == 202, as_files.text
        as_zip = post_zip(c, folder_zip(folder), name="as zip")
        assert as_zip.status_code == 202, as_zip.text
        flat_zip = post_zip(c, folder_zip(folder, top=None))  # scene.json at the zip's root
        assert flat_zip.status_code == 202, flat_zip.text
        for r in (as_files, as_zip, flat_zip):
            job = wait_job(c, r.json()["id"])
            assert job["status"] == "done", job
            assert np.array_equal(image(c, job["id"], tmp_path), expected)
            # The files, hashed, in the view; the one the scene does not use named in a warning.
            assert job["files"]["wood.png"] == sha((NORA / "wood.png").read_bytes())
            assert job["files"]["crate.obj"] == sha((NORA / "crate.obj").read_bytes())
            assert any("not referenced by the scene" in w and "notes.txt" in w
                       for w in job["warnings"]), job["warnings"]
            stored = c.get(f"/jobs/{job['id']}/scene.json").json()
            assert stored["objects"][9]["file"] == "crate.obj"
            assert (capped.data_dir / "jobs" / job["id"] / "files" / "wood.png").read_bytes() == \
                (NORA / "wood.png").read_bytes()
        assert as_files.json()["priority"] == 3 and as_files.json()["name"] == "as files"
        # Deleting the job removes its files.
        job_id = as_files.json()["id"]
        assert c.delete(f"/jobs/{job_id}").status_code == 204
        assert not (capped.data_dir / "jobs" / job_id).exists()


def _refused(r: httpx.Response, status: int, line: str) -> None:
    assert r.status_code == status, (r.status_code, r.text)
    body = r.json()
    assert line in body["errors"], body["errors"]
    field, _, rule = line.partition(": ")
    assert {"field": field, "rule": rule} in body["detail"]


def test_hostile_uploads_get_the_field_and_the_rule(capped, tmp_path):
    folder = textured_folder(tmp_path / "nora")
    scene = (folder / "scene.json").read_bytes()
    wood, crate = (folder / "wood.png").read_bytes(), (folder / "crate.obj").read_bytes()
    good = {"scene.json": scene, "wood.png": wood, "crate.obj": crate}
    dots = "path escapes its folder ('..' or an empty component)"
    with capped.client() as c:
        other = c.post("/jobs", json={"scene": json.loads(
            (ROOT / "tracer" / "scenes" / "smallpaint.json").read_text()) | {
                "render": {"width": 8, "height": 8, "spp": 1}}}).json()["id"]
        wait_job(c, other)
        other_film = capped.data_dir / "jobs" / other / "film.npz"
        film_before = other_film.read_bytes()

        def parts(*named, scene_bytes=scene):
            files = [("scene", ("scene.json", scene_bytes, "application/json"))]
            return c.post("/jobs", files=files + [("files", (n, d, "application/octet-stream"))
                                                  for n, d in named])

        # Zips: slip, absolute, symlink, bomb, too many entries.
        _refused(post_zip(c, zip_of({**good, "../evil.png": b"x"})), 422,
                 f"archive[../evil.png]: {dots}")
        _refused(post_zip(c, zip_of({**good, "/tmp/evil.png": b"x"})), 422,
                 "archive[/tmp/evil.png]: absolute path refused")
        _refused(post_zip(c, zip_of(good, symlinks=[("link.png", "/etc/passwd")])), 422,
                 "archive[link.png]: symbolic link refused (links are never followed)")
        _refused(post_zip(c, zip_of({**good, "zeros.png": bytes(3 << 19)})), 422,
                 "archive[zeros.png]: compressed more than 200:1, refused as a zip bomb "
                 "(setting PAINTFARM_JOB_MAX_COMPRESSION_RATIO)")
        _refused(post_zip(c, zip_of({**good, **{f"x{i}.txt": b"x" for i in range(4)}})), 422,
                 "archive: 7 zip entries exceed the limit of 6 (setting PAINTFARM_JOB_MAX_FILES)")
        _refused(post_zip(c, b"PK\x03\x04 not really"), 422,
                 "archive: not a readable zip file (File is not a zip file)")
        _refused(post_zip(c, zip_of({"wood.png": wood})), 422,
                 "archive: no scene.json at the zip's root or in its one top-level folder")
        # File parts: too many, too big (one, and all together), .., absolute, NUL.
        _refused(parts(*[(f"x{i}.txt", b"x") for i in range(7)]), 422,
                 "files: 7 files exceed the limit of 6 (setting PAINTFARM_JOB_MAX_FILES)")
        _refused(parts(*[(f"x{i}.txt", b"x") for i in range(12)]), 422,
                 "files: more than 6 files (setting PAINTFARM_JOB_MAX_FILES)")
        random = np.random.default_rng(1).bytes
        _refused(parts(("big.png", random((2 << 20) + 1))), 413,
                 "files[big.png]: larger than 2097152 bytes (setting PAINTFARM_JOB_MAX_FILE_BYTES)")
        _refused(parts(("a.png", random(1800 << 10)), ("b.png", random(1800 << 10))), 413,
                 "files: more than 3145728 bytes uncompressed (setting PAINTFARM_JOB_MAX_TOTAL_BYTES)")
        r = parts(("big.png", random(5 << 20)))
        assert r.status_code == 413 and "PAINTFARM_JOB_MAX_UPLOAD_BYTES" in r.json()["errors"][0]
        _refused(parts(("../wood.png", wood)), 422, f"files[../wood.png]: {dots}")
        _refused(parts(("/etc/wood.png", wood)), 422, "files[/etc/wood.png]: absolute path refused")
        # (httpx would send the NUL as %00: the body is written by hand.)
        boundary = "nulnulnul"
        raw = b"".join(
            f'--{boundary}\r\nContent-Disposition: form-data; name="{n}"; filename="'.encode()
            + f.encode() + b'"\r\n\r\n' + d + b"\r\n"
            for n, f, d in [("scene", "scene.json", scene), ("files", "wood\x00.png", wood)]
        ) + f"--{boundary}--\r\n".encode()
        _refused(c.post("/jobs", content=raw, headers={
            "content-type": f"multipart/form-data; boundary={boundary}"}), 422,
            "files[wood\x00.png]: path contains a NUL byte")
        # Another job's folder: out of reach by name, and a path inside this job that happens
        # to say the other's id stays inside this job.
        _refused(parts((f"../{other}/film.npz", b"x")), 422, f"files[../{other}/film.npz]: {dots}")
        sneaky = json.loads(scene)
        sneaky["materials"]["wood"]["albedo"]["file"] = f"../../jobs/{other}/files/wood.png"
        r = parts(("wood.png", wood), ("crate.obj", crate),
                  scene_bytes=json.dumps(sneaky).encode())
        assert r.status_code == 422 and r.json()["errors"][0].startswith(
            "scene.materials.wood.albedo.file: ") and "leaves the scene's folder" in r.text, r.text
        r = parts(("wood.png", wood), ("crate.obj", crate), (f"{other}/film.npz", b"mine"))
        assert r.status_code == 202, r.text
        assert other_film.read_bytes() == film_before
        assert (capped.data_dir / "jobs" / r.json()["id"] / "files" / other / "film.npz"
                ).read_bytes() == b"mine"
        c.post(f"/jobs/{r.json()['id']}/cancel")
        # A file the scene references and that did not come: the scene's field names it.
        _refused(parts(("wood.png", wood)), 422,
                 "scene.objects[9].file: 'crate.obj' does not exist (or is not a file)")
        # The form itself: unknown fields, a bad option, both forms at once, neither.
        _refused(c.post("/jobs", files={"archive": ("a.zip", zip_of(good))}, data={"spp": "4"}),
                 422, "spp: unknown field")
        r = c.post("/jobs", files={"archive": ("a.zip", zip_of(good))}, data={"priority": "high"})
        assert r.status_code == 422 and r.json()["detail"][0]["field"] == "priority", r.text
        _refused(c.post("/jobs", files={"archive": ("a.zip", zip_of(good))},
                        data={"priority": ["1", "2"]}), 422, "priority: sent more than once")
        _refused(c.post("/jobs", files=[("scene", ("s.json", scene)), ("archive", ("a.zip", b""))]),
                 422, "archive: give either the scene with its files or one archive, not both")
        _refused(c.post("/jobs", files={"files": ("wood.png", wood)}), 422,
                 "scene: required: the scene JSON as the part `scene` (with its files as `files` "
                 "parts), or a zip of its folder as `archive`")
        _refused(parts(scene_bytes=b"{not json"), 422,
                 "scene: not valid JSON (line 1 column 2: Expecting property name enclosed in "
                 "double quotes)")
        # Still serving, nothing left half-staged.
        assert c.get("/health").status_code == 200
        assert list((capped.data_dir / "uploads").iterdir()) == []


@pytest.mark.slow  # two renders at 256 spp and three starts of the service: about a minute
def test_restart_mid_job_resumes_with_the_same_bytes(tmp_path):
    folder = textured_folder(tmp_path / "nora", size=32, spp=256)
    expected = cli_render(folder, tmp_path / "cli.exr")
    server = Server(tmp_path / "data")
    server.start()
    try:
        with server.client() as c:
            job_id = post_zip(c, folder_zip(folder)).json()["id"]
            # A second job whose mesh file is changed on disk while the service is down (a
            # comment only: it still loads, but it is not the file the job was made with).
            changed = post_files(c, folder, priority="-5").json()["id"]
            at_kill = wait_job(c, job_id, check=lambda j: j["progress"]["passes_done"] >= 2)
        server.kill9()
        assert at_kill["status"] == "running", at_kill
        files = tmp_path / "data" / "jobs" / job_id / "files"
        assert (files / "wood.png").read_bytes() == (NORA / "wood.png").read_bytes()
        with open(tmp_path / "data" / "jobs" / changed / "files" / "crate.obj", "a") as f:
            f.write("# edited\n")
        server.start()
        with server.client() as c:
            bad = wait_job(c, changed)
            assert bad["status"] == "failed" and "crate.obj" in bad["error"] and \
                "damaged" in bad["error"], bad
            job = wait_job(c, job_id)
            assert job["status"] == "done", job
            assert np.array_equal(image(c, job_id, tmp_path), expected)
            assert job["files"]["wood.png"] == sha((NORA / "wood.png").read_bytes())
        # The film lost while stopped: the job renders again from its kept files, same bits.
        server.stop()
        (tmp_path / "data" / "jobs" / job_id / "film.npz").unlink()
        server.start()
        with server.client() as c:
            job = wait_job(c, job_id)
            assert job["status"] == "done", job
            assert np.array_equal(image(c, job_id, tmp_path), expected)
    finally:
        server.stop()
