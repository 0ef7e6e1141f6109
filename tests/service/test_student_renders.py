"""A student's own render graded against paintfarm's reference of its scene: a batch whose
assignment says reference.own_scene renders each submission's scene as the reference and tests
the student's image for bias (service/course/bias.py), with a bias map in the feedback."""
import json

import numpy as np

from service.course.report import read_csv
from tests.helpers import render as render_film
from tests.service.conftest import room
from tests.service.test_batches import paintfarm
from tracer import parse_scene, read_image, write_image

ASSIGNMENT = {
    "name": "own renders", "budget": {"spp": 512},
    "reference": {"own_scene": True},
    "tests": [{"name": "scene is valid", "points": 1, "rule": {"kind": "valid_scene"}},
              {"name": "the render is unbiased", "points": 5, "rule": {"kind": "unbiased"}}]}


def render(scene_file, out, spp, seed):
    """A student's render of scene_file at spp and seed, written to out (linear EXR). In this
    process: a `paintfarm render` per image cost a process and a worker pool each, and the
    batch grades the image, not how it was made (test_cli runs the command)."""
    scene = json.loads(scene_file.read_text())
    scene["render"] = {**scene["render"], "spp": spp, "seed": seed}
    write_image(out, render_film(parse_scene(scene)).image())


def srgb(x):
    x = np.clip(x, 0, 1)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055).astype(np.float32)


def test_batch_grades_students_own_renders_for_bias(tmp_path):
    course = tmp_path / "course"
    scene = room(32, 32, spp=16)
    for student in ("ok", "gamma", "dim", "norender"):
        (course / student).mkdir(parents=True)
        (course / student / "scene.json").write_text(json.dumps(scene))
    render(course / "ok" / "scene.json", course / "ok" / "image.exr", 16, 12345)
    # Double gamma: the sRGB curve applied to a linear render that is then handed in as linear.
    render(course / "ok" / "scene.json", tmp_path / "g.exr", 64, 777)
    write_image(course / "gamma" / "image.exr", srgb(read_image(tmp_path / "g.exr")))
    # A renderer that loses a fifth of the light (its lamp is dimmer than the scene says).
    dim = json.loads(json.dumps(scene))
    for m in dim["materials"].values():
        if isinstance(m.get("emission"), (int, float)) and m["emission"] > 0:
            m["emission"] *= 0.8
    (tmp_path / "dim.json").write_text(json.dumps(dim))
    render(tmp_path / "dim.json", course / "dim" / "image.exr", 64, 778)
    a = tmp_path / "a.json"
    a.write_text(json.dumps(ASSIGNMENT))
    out = tmp_path / "out"
    paintfarm("batch", str(course), "-o", str(out), "--assignment", str(a), "--workers", "2",
              "--quiet")
    report = {r["student"]: r for r in read_csv(out / "report.csv")}
    assert report["norender"]["status"] == "invalid"
    assert "submission: no render" in report["norender"]["errors"]
    scores = {s: json.loads((out / s / "results.json").read_text()) for s in ("ok", "gamma", "dim")}
    unbiased = {s: r["tests"][1] for s, r in scores.items()}
    assert unbiased["ok"]["score"] == 5, unbiased["ok"]["output"]
    assert "consistent with the reference" in unbiased["ok"]["output"]
    for s in ("gamma", "dim"):
        assert unbiased[s]["score"] == 0 and "biased:" in unbiased[s]["output"], unbiased[s]
        bias_map = out / s / "bias.png"
        assert bias_map.read_bytes()[:4] == b"\x89PNG"
    # The reference rendered at the assignment's spp; the image shown is the student's.
    assert report["ok"]["spp"] == "512"
    assert np.array_equal(read_image(out / "ok" / "image.exr"), read_image(course / "ok" / "image.exr"))
    assert "bias.png" in (out / "index.html").read_text()
