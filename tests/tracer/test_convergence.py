"""Error estimates and next-event estimation, against the Mitsuba 3 reference of the room."""
import json
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import render
from tracer import load_scene, parse_scene, relmse

#: A copy of ../shared/refs/smallpaint_256.*: Mitsuba 3, 16384 spp (see its .json).
REFS = Path(__file__).resolve().parents[1] / "data"


def room(**render_opts):
    d = load_scene().model_dump(mode="json")
    d["render"].update(render_opts)
    return parse_scene(d)


def test_nee_and_path_converge_to_the_same_mean_and_nee_has_less_variance():
    nee = render(room(width=32, height=32, spp=512, integrator="nee", sampler="random"))
    path = render(room(width=32, height=32, spp=512, integrator="path", sampler="random"))
    a, b = nee.image(), path.image()
    n = a[..., 0].size * 3
    var = (nee.variance_of_mean().sum() + path.variance_of_mean().sum()) / n ** 2
    z = (a.mean() - b.mean()) / np.sqrt(var)
    assert abs(z) < 4.0, z
    # Each quadrant and channel too. (Not per pixel: where path tracing has not met a caustic's
    # rare, bright paths yet, its sample variance understates its error.)
    va, vb = nee.variance_of_mean(), path.variance_of_mean()
    for ys in (slice(0, 16), slice(16, 32)):
        for xs in (slice(0, 16), slice(16, 32)):
            for c in range(3):
                m = 16 * 16
                zq = (a[ys, xs, c].mean() - b[ys, xs, c].mean()) / np.sqrt(
                    (va[ys, xs, c].sum() + vb[ys, xs, c].sum()) / m ** 2)
                assert abs(zq) < 4.5, (ys, xs, c, zq)
    # Lower variance: in the typical pixel by far, and on average (where caustic fireflies,
    # which both integrators find only by BSDF sampling, weigh in).
    assert np.median(va) < 0.2 * np.median(vb)
    assert va.mean() < vb.mean()


def test_nee_is_left_out_without_emissive_spheres():
    from tracer import compile_scene
    d = json.loads(Path(load_scene.__globals__["BUILTIN_SCENES"] / "smallpaint.json").read_text())
    d["objects"] = [o for o in d["objects"] if o["material"] != "lamp"]
    d["objects"].append({"type": "plane", "point": [0, 2.9, 0], "normal": [0, -1, 0],
                         "material": {"type": "diffuse", "albedo": 0, "emission": 1}})
    assert not compile_scene(parse_scene(d)).features.nee
    assert compile_scene(load_scene()).features.nee


@pytest.mark.parametrize("sampler", ["random", "halton", "sobol"])
@pytest.mark.parametrize("integrator", ["nee", "path"])
def test_estimated_error_is_honest(sampler, integrator):
    """The film's own relMSE estimate agrees with the true error (measured against the Mitsuba
    reference, less the reference's own variance) within a factor of 1.5."""
    ref = np.load(REFS / "smallpaint_256.npy").astype(np.float64)
    ref_var = np.load(REFS / "smallpaint_256.var.npy")
    spp = 16 if integrator == "nee" else 48
    film = render(room(width=256, height=256, spp=spp, sampler=sampler, integrator=integrator))
    true = relmse(film.image(), ref, ref_var)
    estimate = film.estimated_relmse(independent_samples=sampler == "random")
    assert 1 / 1.5 < estimate / true < 1.5, (estimate, true)


def test_mean_matches_the_mitsuba_reference():
    """Physically normalised: the image converges to Mitsuba 3's. Per-channel image means agree
    within 4 sigma of our own noise plus the reference's."""
    ref = np.load(REFS / "smallpaint_256.npy").astype(np.float64)
    ref_var = np.load(REFS / "smallpaint_256.var.npy")
    film = render(room(width=256, height=256, spp=32, sampler="random"))
    n = ref[..., 0].size
    for c in range(3):
        var = (film.variance_of_mean()[..., c].sum() + ref_var[..., c].sum()) / n ** 2
        z = (film.image()[..., c].mean() - ref[..., c].mean()) / np.sqrt(var)
        assert abs(z) < 4.0, (c, z)


@pytest.mark.parametrize("shape", [(1, 1, 3), (2, 9, 1), (5, 7, 3), (64, 48, 3)])
def test_3x3_median_is_exactly_the_median_of_each_window(shape):
    """The error estimate's 3x3 median (sorted columns, then three medians of three) selects
    the same value np.median does, ties and image edges included."""
    from tracer.film import _median
    rng = np.random.default_rng(7)
    h, w = shape[:2]
    for img in (rng.random(shape), rng.integers(0, 3, shape).astype(np.float64),
                np.where(rng.random(shape) < 0.05, 1e6, rng.random(shape))):  # fireflies
        p = np.pad(img, ((1, 1), (1, 1), (0, 0)), mode="edge")
        windows = np.stack([p[i:i + h, j:j + w] for i in range(3) for j in range(3)])
        assert np.array_equal(_median(img, 3), np.median(windows, axis=0))
