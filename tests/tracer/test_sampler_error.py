"""The default sampler against random and Halton at equal samples per pixel (issue 10).

Every comparison is between unbiased estimators of the same image, so their error is their
variance: measured per pixel over pixels of equal expectation (the furnace), over seeds (the
glassy box), or against the Mitsuba 3 reference (the room)."""
import numpy as np
import pytest

from tests.helpers import render, scene
from tests.tracer.test_convergence import REFS, room
from tracer import relmse

WHITE = {"type": "diffuse", "albedo": 0.85}


def nested_furnace(albedo, **opts):
    """The issue's furnace: the camera inside an emitting sphere, a second one inside it; every
    pixel is 1 / (1 - albedo)."""
    mat = {"type": "diffuse", "albedo": albedo, "emission": 1.0}
    return scene([{"type": "sphere", "center": [0, 0, 0], "radius": 10.0, "material": mat},
                  {"type": "sphere", "center": [0, 0, -4], "radius": 2.0, "material": mat}],
                 width=32, height=32, spp=64, **opts)


def glassy_box(**opts):
    """What students make: a bright closed box (albedo 0.85), a small light, two glass spheres
    and a mirror sphere. Long paths, caustics."""
    walls = [((0, -1, 0), (0, 1, 0)), ((0, 3, 0), (0, -1, 0)), ((-2, 0, 0), (1, 0, 0)),
             ((2, 0, 0), (-1, 0, 0)), ((0, 0, -4), (0, 0, 1)), ((0, 0, 1.5), (0, 0, -1))]
    objects = [{"type": "plane", "point": p, "normal": n, "material": "white"} for p, n in walls]
    objects += [
        {"type": "sphere", "center": [0, 2.6, -2.5], "radius": 0.3,
         "material": {"type": "diffuse", "albedo": 0, "emission": 30}},
        {"type": "sphere", "center": [-0.8, -0.4, -2.5], "radius": 0.6, "material": {"type": "glass"}},
        {"type": "sphere", "center": [0.8, -0.5, -2.0], "radius": 0.5, "material": {"type": "glass"}},
        {"type": "sphere", "center": [0.3, 0.2, -3.3], "radius": 0.4,
         "material": {"type": "mirror", "albedo": 0.95}}]
    return scene(objects, {"white": WHITE}, camera={"position": [0, 1, 0.5], "look_at": [0, 0, -2.5]},
                 **opts)


@pytest.mark.parametrize("albedo", [0.5, 0.9, 0.99])
def test_furnace_variance_at_most_randoms(albedo):
    images = {s: render(nested_furnace(albedo, sampler=s)).image() for s in ("random", "sobol")}
    expected = 1.0 / (1.0 - albedo)
    var = {s: img.var() for s, img in images.items()}
    assert var["sobol"] <= var["random"], var
    # And unbiased: the image mean within 5 standard errors.
    img = images["sobol"]
    assert abs(img.mean() - expected) < 5 * np.sqrt(var["sobol"] / img[..., 0].size), img.mean()


def test_glassy_box_relmse_at_most_random_and_halton():
    seeds = range(4)
    images = {s: np.array([render(glassy_box(width=40, height=40, spp=32, sampler=s, seed=k)).image()
                           for k in seeds]) for s in ("random", "halton", "sobol")}
    converged = np.mean([v.mean(0) for v in images.values()], axis=0)  # the best stand-in we have
    error = {s: float(np.mean(v.var(0, ddof=1) / (converged ** 2 + 0.01))) for s, v in images.items()}
    assert error["sobol"] <= error["random"] and error["sobol"] <= error["halton"], error


@pytest.mark.parametrize("integrator, spp", [("nee", 64), ("path", 48)])
def test_room_relmse_at_most_random_and_halton(integrator, spp):
    ref = np.load(REFS / "smallpaint_256.npy").astype(np.float64)
    ref_var = np.load(REFS / "smallpaint_256.var.npy")
    error = {s: relmse(render(room(width=256, height=256, spp=spp, sampler=s,
                                   integrator=integrator)).image(), ref, ref_var)
             for s in ("random", "halton", "sobol")}
    assert error["sobol"] <= error["random"] and error["sobol"] <= error["halton"], error
