"""Conductors, rough glass and a checkerboard in the kernel: the materials scene (without the
sky) renders the same bits whatever the tile size and pass split, and nothing invalid. Its
accuracy against Mitsuba is a measurement (docs/performance.md, bench/materials_check.py).

A clear glass marble joins the scene here: with it the scene has the feature set of the
conductor stability cases (tests/stability_materials.py) and of the example course's metals
(examples/course/oscar.json), so the test session compiles one kernel for the three."""
import json
from pathlib import Path

import numpy as np

from tests.helpers import render
from tracer import compile_scene, parse_scene

SCENE = Path(__file__).resolve().parents[1] / "data" / "materials_noenv.json"


#: A clear glass marble on the floor, in view.
MARBLE = {"type": "sphere", "center": [0.65, 0.25, 1.2], "radius": 0.25,
          "material": {"type": "glass", "ior": 1.5}}


def _scene(w=24, h=18, spp=4):
    d = json.loads(SCENE.read_text())
    d["render"].update(width=w, height=h, spp=spp)
    d["objects"].append(MARBLE)
    return parse_scene(d)


def test_features_of_the_materials_scene():
    f = compile_scene(_scene()).features
    assert f.conductor and f.rough_glass and f.checkerboard and f.nee and f.glass
    assert not (f.images or f.mirror)


def test_tile_size_and_pass_split_do_not_change_a_bit():
    sc = _scene()
    a = render(sc)
    b = render(sc, tile_size=8, passes=[1, 3])
    assert np.array_equal(a.image(), b.image())
    assert a.invalid == 0 and np.isfinite(a.image()).all() and a.image().max() > 0.0
