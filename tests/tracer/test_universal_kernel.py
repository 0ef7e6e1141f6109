"""The universal kernel (tracer.specialise.UNIVERSAL) renders every scene the bits of the scene's
own kernel variant, so a job may render on it while its own compiles and move to its own mid-job
(tracer.specialise.rendering_variant) with no trace in the image.

Checked on every case of the stored images of test_kernel_variants and test_triangles (rendered
by the scenes' own variants), through the float64 BVH and through Embree, and on every feature
set of the example course (conductors, rough glass, both textures, the thin lens, the sky),
against the scene's own variant. The default run renders every scene of the suite on the
universal kernel (tests/conftest.py), so the course's own variants, a compile each, are compared
under `-m slow`; the default run mixes the kernels on the room, whose own variant the session
compiles anyway.
"""
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import render
from tests.tracer.test_kernel_variants import DATA, _cases
from tests.tracer.test_triangles import no_triangles_cases
from tracer import SceneError, compile_scene, embree_available, load_scene, parse_scene
from tracer.specialise import UNIVERSAL, kernel_features

COURSE = Path(__file__).resolve().parents[2] / "examples" / "course"


def test_the_stored_images_of_every_feature_set():
    base = np.load(DATA / "kernel_variants_base.npz")
    for name, d in _cases().items():
        for backend in ["bvh"] + (["embree"] if embree_available() else []):
            if backend == "embree" and not compile_scene(parse_scene(d)).features.triangles:
                continue
            image = render(parse_scene(d), backend=backend, variant=UNIVERSAL).image()
            assert np.array_equal(image, base[name]), (name, backend)


def test_the_stored_images_of_the_scenes_without_triangles():
    for key, d, expected in no_triangles_cases():
        assert np.array_equal(render(parse_scene(d), variant=UNIVERSAL).image(), expected), key


def _course_scenes() -> dict:
    """One scene of each feature set in the example course (its broken submissions left out)."""
    out = {}
    for path in sorted(COURSE.rglob("*.json")):
        try:
            scene = load_scene(str(path))
        except (SceneError, UnicodeDecodeError):
            continue
        d = scene.model_dump(mode="json")
        d["render"].update(width=20, height=16, spp=4)
        small = parse_scene(d, base_dir=path.parent)
        out.setdefault(kernel_features(compile_scene(small).features), (path.name, small))
    return out


@pytest.mark.slow
def test_every_feature_set_of_the_course_against_its_own_variant():
    scenes = _course_scenes()
    tags = {f.tag() for f in scenes}
    for flag in ("conductor", "rough_glass", "checkerboard", "images", "thin_lens", "environment",
                 "embree"):
        assert any(getattr(f, flag) for f in scenes), flag
    for features, (name, scene) in scenes.items():
        own = render(scene, variant="own").image()
        universal = render(scene, variant=UNIVERSAL).image()
        assert np.isfinite(own).all() and own.max() > 0.0, name
        assert np.array_equal(universal, own), (name, features.tag())
    assert len(tags) >= 4


def test_tiles_of_one_image_may_come_from_either_kernel():
    """Half the passes on one, half on the other: the bits of either alone (as a job that moves
    to its own kernel mid-way renders). The room: lights chosen by power, next-event estimation
    and Russian roulette, read at run time by the universal kernel."""
    from tracer import DEFAULT_SCENE, Film, render_tile, tile_grid
    d = load_scene(DEFAULT_SCENE).model_dump(mode="json")
    d["render"].update(width=20, height=16, spp=4)
    sc = parse_scene(d)
    whole = render(sc, passes=[2, 2], variant="own").image()
    compiled = compile_scene(sc)
    film = Film(compiled.width, compiled.height)
    tiles = tile_grid(compiled.width, compiled.height, 8)
    for i, rect in enumerate(tiles):
        first = render_tile(compiled, rect.x0, rect.y0, rect.w, rect.h, 0, 2,
                            variant=UNIVERSAL if i % 2 else compiled.features)
        film.store(first)
    for i, rect in enumerate(tiles):
        film.store(render_tile(compiled, rect.x0, rect.y0, rect.w, rect.h, 2, 2,
                               film.tile_state(rect),
                               variant=compiled.features if i % 2 else UNIVERSAL))
    assert np.array_equal(film.image(), whole)
