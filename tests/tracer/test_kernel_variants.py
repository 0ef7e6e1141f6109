"""The kernels' compile split changes no bit: every feature set renders what the kernels with
every helper inlined at Numba IR level rendered (tests/data/kernel_variants_base.npz, written
by tests/data/make_kernel_variants_base.py from the commit before the split)."""
import importlib.util
from pathlib import Path

import numpy as np

from tests.helpers import render
from tracer import compile_scene, parse_scene

DATA = Path(__file__).resolve().parents[1] / "data"


def _cases() -> dict[str, dict]:
    spec = importlib.util.spec_from_file_location("make_kernel_variants_base",
                                                  DATA / "make_kernel_variants_base.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.cases()


def test_the_cases_cover_every_feature():
    features = [compile_scene(parse_scene(d)).features for d in _cases().values()]
    for name in ["spheres", "planes", "diffuse", "mirror", "glass", "emission", "nee", "triangles",
                 "bvh", "triangle_lights"]:
        assert any(getattr(f, name) for f in features), name
        if name not in ("diffuse", "emission"):  # every case's light is a diffuse emitter
            assert not all(getattr(f, name) for f in features), name
    assert len(set(features)) >= 8


def test_every_feature_set_renders_the_bits_of_the_all_inlined_kernels():
    base = np.load(DATA / "kernel_variants_base.npz")
    cases = _cases()
    assert sorted(base.files) == sorted(cases)
    for name, d in cases.items():
        image = render(parse_scene(d)).image()
        assert np.isfinite(image).all() and image.max() > 0.0, name
        assert np.array_equal(image, base[name]), name
