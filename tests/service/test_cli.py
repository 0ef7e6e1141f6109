"""The paintfarm command line, as a user runs it."""
import json
import os
import subprocess
import sys

import numpy as np

from tests.service.conftest import ROOT, room
from tracer import compile_scene, read_image


def paintfarm(*args, check=True, env=None):
    return subprocess.run([sys.executable, "-m", "service.cli", *args], cwd=ROOT, check=check,
                          capture_output=True, text=True, timeout=300, env=env)


def test_render_writes_images_and_reports(tmp_path):
    out = paintfarm("render", "--size", "24x16", "--spp", "6", "--workers", "2", "--quiet",
                    "--tile-size", "8", "-o", str(tmp_path / "a.exr")).stdout
    assert "samples/s" in out and "rays/s" in out and "convergence" in out
    img = read_image(tmp_path / "a.exr")
    assert img.shape == (16, 24, 3) and np.isfinite(img).all()
    paintfarm("render", "smallpaint_lecture.json", "--size", "8x8", "--spp", "2", "--quiet",
              "-o", str(tmp_path / "b.png"))
    assert (tmp_path / "b.png").read_bytes()[:4] == b"\x89PNG"


def test_after_warm_a_new_kind_of_scene_renders_at_once_on_the_universal_kernel(tmp_path):
    """`paintfarm warm` (the README's set-up step) leaves the universal kernel on disk; a scene
    whose own kernel no process has compiled then renders on it, the bits of its own."""
    from tests.helpers import render
    from tracer import parse_scene
    from tracer.specialise import UNIVERSAL, kernel_ready
    out = paintfarm("warm", "--universal-only").stdout
    assert out.startswith("the universal kernel: ")
    d = room()
    d["render"].update(width=16, height=12, spp=2, integrator="path")  # no NEE
    d["camera"].update(aperture_radius=0.05, focus_distance=3.0)  # a lens: no test's other scene
    path = tmp_path / "lens.json"
    path.write_text(json.dumps(d))
    assert not kernel_ready(compile_scene(parse_scene(d)).features)
    # As a user's machine renders it: the scene's own compile starts in the background.
    own_when_ready = {k: v for k, v in os.environ.items() if k != "PAINTFARM_UNIVERSAL_FIRST"}
    out = paintfarm("render", str(path), "--workers", "2", "--quiet", "--tile-size", "8",
                    "-o", str(tmp_path / "lens.exr"), env=own_when_ready).stdout
    assert "rendered on the universal kernel while the scene's own compiled" in out
    expected = render(parse_scene(d), tile_size=8, variant=UNIVERSAL).image().astype(np.float32)
    assert np.array_equal(read_image(tmp_path / "lens.exr"), expected)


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
