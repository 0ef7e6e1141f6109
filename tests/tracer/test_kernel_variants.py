"""Each scene's own kernel variant renders the stored images of every feature set
(tests/data/kernel_variants_base.npz, written by tests/data/make_kernel_variants_base.py), so a
change that moves a bit shows. They were first rendered by the commit before the kernels'
compile split (every helper inlined at Numba IR level), which the split matched bit for bit, and
rendered again when the kernels' fused multiply-adds became explicit (kernels.vec.fma) and when
the samplers' azimuths moved to kernels.trig, which moved the last bits of every image on purpose. Triangles trace
through the float64 BVH here (backend="bvh"), the backend those images were made with; Embree's
renders of the same cases are compared to them too. Each distinct feature set is a compile of
its own (20-85 s): the default run compares the room's own variant, which the session compiles
anyway, and renders every case on the universal kernel (test_universal_kernel); `-m slow`
compares every case's own variant, through the BVH and through Embree."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import compiled_for_the_session, render
from tracer import compile_scene, parse_scene

DATA = Path(__file__).resolve().parents[1] / "data"


def _cases() -> dict[str, dict]:
    spec = importlib.util.spec_from_file_location("make_kernel_variants_base",
                                                  DATA / "make_kernel_variants_base.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.cases()


def test_the_cases_cover_every_feature():
    features = [compile_scene(parse_scene(d), backend="bvh").features for d in _cases().values()]
    for name in ["spheres", "planes", "diffuse", "mirror", "glass", "emission", "nee", "triangles",
                 "bvh", "triangle_lights"]:
        assert any(getattr(f, name) for f in features), name
        if name not in ("diffuse", "emission"):  # every case's light is a diffuse emitter
            assert not all(getattr(f, name) for f in features), name
    assert len(set(features)) >= 7


#: Cases rendered here through Embree only, where it loads (the next test): the built-in
#: cornell.json, whose feature set through the float64 BVH no other test compiles. Its linear
#: loop of triangles is cornell_quad's too.
EMBREE_ONLY = {"cornell.json"}


def _own_variants_render_the_stored_images(every: bool) -> int:
    from tracer import embree_available
    base = np.load(DATA / "kernel_variants_base.npz")
    cases = _cases()
    assert sorted(base.files) == sorted(cases)
    checked = 0
    for name, d in cases.items():
        if name in EMBREE_ONLY and embree_available():
            continue
        if not every and not compiled_for_the_session(
                compile_scene(parse_scene(d), backend="bvh").features):
            continue
        image = render(parse_scene(d), backend="bvh", variant="own").image()
        assert np.isfinite(image).all() and image.max() > 0.0, name
        assert np.array_equal(image, base[name]), name
        checked += 1
    return checked


def test_the_rooms_own_variant_renders_its_stored_images():
    """The own variant the session compiles anyway; every other feature set renders its stored
    image on the universal kernel in the default run (test_universal_kernel)."""
    assert _own_variants_render_the_stored_images(every=False) >= 1


@pytest.mark.slow
def test_every_feature_set_renders_the_bits_of_the_all_inlined_kernels():
    assert _own_variants_render_the_stored_images(every=True) >= 7


@pytest.mark.slow
def test_triangles_through_embree_render_the_same_bits():
    """Embree names the triangle, float64 computes the hit on it: every case with triangles
    renders with Embree the bits the float64 BVH and linear loop rendered."""
    from tracer import embree_available
    if not embree_available():
        return
    base = np.load(DATA / "kernel_variants_base.npz")
    checked = 0
    for name, d in _cases().items():
        compiled = compile_scene(parse_scene(d))
        if not compiled.features.triangles:
            continue
        assert compiled.features.embree, name
        assert np.array_equal(render(parse_scene(d), variant="own").image(), base[name]), name
        checked += 1
    assert checked >= 3
