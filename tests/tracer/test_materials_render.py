"""Conductors, rough glass and a checkerboard in the kernel: the materials scene (issue 17's,
without the sky) renders the same bits whatever the tile size and pass split, and nothing
invalid. Its accuracy against Mitsuba is a measurement (README, bench/materials_check.py)."""
import json
from pathlib import Path

import numpy as np

from tests.helpers import render
from tracer import compile_scene, parse_scene

SCENE = Path(__file__).resolve().parents[1] / "data" / "materials_noenv.json"


def _scene(w=24, h=18, spp=4):
    d = json.loads(SCENE.read_text())
    d["render"].update(width=w, height=h, spp=spp)
    return parse_scene(d)


def test_features_of_the_materials_scene():
    f = compile_scene(_scene()).features
    assert f.conductor and f.rough_glass and f.checkerboard and f.nee
    assert not (f.images or f.mirror or f.glass)


def test_tile_size_and_pass_split_do_not_change_a_bit():
    sc = _scene()
    a = render(sc)
    b = render(sc, tile_size=8, passes=[1, 3])
    assert np.array_equal(a.image(), b.image())
    assert a.invalid == 0 and np.isfinite(a.image()).all() and a.image().max() > 0.0
