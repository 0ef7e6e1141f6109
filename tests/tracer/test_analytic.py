"""Analytic scenes: answers known in closed form."""
import math

import numpy as np
import pytest

from tests.helpers import furnace, render, scene, zscore
from tracer import compile_scene, load_scene
from tracer.kernels.bsdf import fresnel_exact, fresnel_schlick

EMITTER = {"type": "diffuse", "albedo": 0.0, "emission": [2.0, 3.0, 5.0]}


@pytest.mark.parametrize("albedo", [0.5, 0.9, 0.99])
@pytest.mark.parametrize("sampler", ["random", "halton", "sobol"])
def test_white_furnace(albedo, sampler):
    film = render(furnace(albedo, emission=0.5, sampler=sampler, spp=64))
    expected = 0.5 / (1.0 - albedo)
    z = zscore(film, expected, independent=sampler == "random")
    assert abs(z) < 5.0, (film.image().mean(), expected, z)
    assert abs(film.image().mean() / expected - 1.0) < 0.05


@pytest.mark.parametrize("sampling", ["uniform", "cosine"])
@pytest.mark.parametrize("roulette", ["fixed", "throughput"])
def test_furnace_all_lecture_options(sampling, roulette):
    sc = furnace(0.8, emission=1.0, sampler="random", diffuse_sampling=sampling, spp=64,
                 russian_roulette={"mode": roulette})
    film = render(sc)
    assert abs(zscore(film, 5.0)) < 5.0


def test_emitter_seen_directly_is_exact():
    sc = scene([{"type": "sphere", "center": [0, 0, -3], "radius": 100.0, "material": EMITTER}],
               camera={"position": [0, 0, 0], "look_at": [0, 0, -1]})
    img = render(sc).image()
    assert np.array_equal(img, np.broadcast_to([2.0, 3.0, 5.0], img.shape))


@pytest.mark.parametrize("integrator", ["path", "nee"])
def test_glass_of_ior_one_is_invisible(integrator):
    glass = {"type": "glass", "ior": 1.0}
    sc = scene([{"type": "sphere", "center": [0, 0, 0], "radius": 50.0, "material": EMITTER},
                {"type": "sphere", "center": [0, 0, -4], "radius": 1.5, "material": glass}],
               integrator=integrator)
    film = render(sc)
    img = film.image()
    np.testing.assert_allclose(img, np.broadcast_to([2.0, 3.0, 5.0], img.shape), rtol=1e-12)
    assert np.all(film.variance_of_mean() < 1e-20)


def test_fresnel_values():
    assert fresnel_exact(1.0, 1 / 1.5)[0] == pytest.approx(0.04, abs=1e-12)
    assert fresnel_exact(math.cos(math.radians(45)), 1 / 1.5)[0] == pytest.approx(0.050240, abs=5e-7)
    # From inside glass at 45 degrees: sin(theta_t) = 1.5 sin 45 > 1, total internal reflection.
    assert fresnel_exact(math.cos(math.radians(45)), 1.5) == (1.0, 0.0)
    assert fresnel_schlick(math.cos(math.radians(45)), 1.5) == (1.0, 0.0)
    assert fresnel_schlick(1.0, 1 / 1.5)[0] == pytest.approx(0.04, abs=1e-12)


def test_fresnel_energy_and_symmetry():
    # Reflectance is the same both ways through an interface (Stokes relations).
    for theta in np.linspace(0.0, 1.5, 16):
        ci = math.cos(theta)
        f_in, ct = fresnel_exact(ci, 1 / 1.5)
        f_out, _ = fresnel_exact(ct, 1.5)
        assert 0.0 <= f_in <= 1.0
        assert f_in == pytest.approx(f_out, abs=1e-12)


def test_mirror_room_of_lights_is_exact():
    # A mirror of albedo a in front of a uniform emitter: every pixel is Le (1 + a)? No: a ray that
    # hits the mirror sees Le * a, one that misses sees Le.
    mirror = {"type": "mirror", "albedo": 0.5}
    # The glass sphere outside the emitter is never reached: it gives the scene the room's
    # feature set, so the test session compiles one kernel fewer.
    sc = scene([{"type": "sphere", "center": [0, 0, 0], "radius": 50.0, "material": EMITTER},
                {"type": "plane", "point": [0, 0, -5], "normal": [0, 0, 1], "material": mirror},
                {"type": "sphere", "center": [1000, 0, 0], "radius": 1.0, "material": {"type": "glass"}}])
    assert compile_scene(sc).features.tag() == compile_scene(load_scene("smallpaint.json")).features.tag()
    img = render(sc).image()
    np.testing.assert_allclose(img, np.broadcast_to([1.0, 1.5, 2.5], img.shape), rtol=1e-12)
