"""The paintfarm command line, as a user runs it."""
import json
import subprocess
import sys

import numpy as np

from tests.service.conftest import ROOT, room
from tracer import read_image


def paintfarm(*args, check=True):
    return subprocess.run([sys.executable, "-m", "service.cli", *args], cwd=ROOT, check=check,
                          capture_output=True, text=True, timeout=300)


def test_render_writes_images_and_reports(tmp_path):
    out = paintfarm("render", "--size", "24x16", "--spp", "6", "--workers", "2", "--quiet",
                    "--tile-size", "8", "-o", str(tmp_path / "a.exr")).stdout
    assert "samples/s" in out and "rays/s" in out and "convergence" in out
    img = read_image(tmp_path / "a.exr")
    assert img.shape == (16, 24, 3) and np.isfinite(img).all()
    paintfarm("render", "smallpaint_lecture.json", "--size", "8x8", "--spp", "2", "--quiet",
              "-o", str(tmp_path / "b.png"))
    assert (tmp_path / "b.png").read_bytes()[:4] == b"\x89PNG"


def test_render_replays_one_sample():
    out = paintfarm("render", "--size", "32x32", "--pixel", "16,30", "--sample", "3").stdout
    assert out.startswith("pixel (16, 30) sample 3: radiance (")
    assert "depth   0" in out
    bad = paintfarm("render", "--size", "32x32", "--pixel", "40,3", check=False)
    assert bad.returncode != 0 and "outside the 32x32 image" in bad.stderr


def test_bad_scene_is_reported_by_field(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps({"objects": [{"type": "sphere", "center": [0, 0, 0], "radius": -1,
                                          "material": {"type": "diffuse"}}]}))
    r = paintfarm("render", str(p), "-o", str(tmp_path / "x.png"), check=False)
    assert r.returncode != 0 and "objects[0].radius: must be > 0" in r.stderr


def test_bench_json():
    out = json.loads(paintfarm("bench", "--size", "16x16", "--spp", "2", "--workers", "1",
                               "--json").stdout)
    assert out["samples_per_s"] > 0 and out["rays_per_sample"] > 1 and out["workers"] == 1


def test_submit_waits_and_fetches(server, tmp_path):
    p = tmp_path / "s.json"
    p.write_text(json.dumps(room(20, 12, spp=4)))
    out = paintfarm("submit", str(p), "--server", server.url, "-o", str(tmp_path / "s.png"),
                    "--quiet").stdout
    assert "done (spp)" in out
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"


def test_submit_sends_a_textured_scene_with_its_files(server, tmp_path):
    """A scene whose OBJ and PNG are files goes up with them (multipart) and renders the bits
    `paintfarm render` gives for the same folder."""
    from tests.service.test_job_files import cli_render, textured_folder
    folder = textured_folder(tmp_path / "nora", size=16, spp=2)
    expected = cli_render(folder, tmp_path / "cli.exr")
    out = paintfarm("submit", str(folder / "scene.json"), "--server", server.url, "--quiet",
                    "--priority", "2", "--no-adaptive", "-o", str(tmp_path / "s.exr")).stdout
    assert "done (spp)" in out, out
    assert np.array_equal(read_image(tmp_path / "s.exr"), expected)
