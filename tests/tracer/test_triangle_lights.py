"""Triangle lights: the cornell_quad scene against its Mitsuba 3 reference, next-event
estimation against path tracing, and a quad light against a sphere light of the same power."""
import json
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import render
from tracer import parse_scene

#: Copies of ../shared/scenes/cornell_quad.json and ../shared/refs/cornell_quad_256.* (Mitsuba 3,
#: 16384 spp, see its .json).
DATA = Path(__file__).resolve().parents[1] / "data"
BLOCK_Z = 4.5  # 48 block/channel z-scores: |z| > 4.5 by chance has probability ~3e-4


def cornell(**render_opts) -> dict:
    d = json.loads((DATA / "cornell_quad.json").read_text())
    d["render"].update(render_opts)
    return d


def downsample(a: np.ndarray, k: int) -> np.ndarray:
    h, w = a.shape[0] // k, a.shape[1] // k
    return a.reshape(h, k, w, k, 3).mean(axis=(1, 3))


def test_cornell_quad_matches_mitsuba():
    """At 64x64 a pixel is the mean of 4x4 reference pixels (box filter both). The image mean is
    within 1% of Mitsuba's in every channel, and no block of a 4x4 grid is off beyond noise."""
    ref = np.load(DATA / "cornell_quad_256.npy").astype(np.float64)
    ref_var = np.load(DATA / "cornell_quad_256.var.npy")
    film = render(parse_scene(cornell(width=64, height=64, spp=128, sampler="random")))
    img, var = film.image(), film.variance_of_mean()
    r = downsample(ref, 4)
    r_var = downsample(ref_var, 4) / 16  # the variance of a mean of 16 pixels
    ratio = img.mean(axis=(0, 1)) / r.mean(axis=(0, 1))
    assert np.all(np.abs(ratio - 1.0) < 0.01), ratio
    for by in range(4):
        for bx in range(4):
            block = (slice(16 * by, 16 * by + 16), slice(16 * bx, 16 * bx + 16))
            for c in range(3):
                n = 16 * 16
                z = (img[block][..., c].mean() - r[block][..., c].mean()) / np.sqrt(
                    (var[block][..., c].sum() + r_var[block][..., c].sum()) / n ** 2)
                assert abs(z) < BLOCK_Z, (by, bx, c, z)


@pytest.fixture(scope="module")
def quad_nee():
    return render(parse_scene(cornell(width=32, height=32, spp=256, sampler="random")))


def test_nee_on_a_quad_light_agrees_with_path_tracing(quad_nee):
    path = render(parse_scene(cornell(width=32, height=32, spp=256, sampler="random",
                                      integrator="path")))
    a, b = quad_nee.image(), path.image()
    va, vb = quad_nee.variance_of_mean(), path.variance_of_mean()
    for c in range(3):
        n = a[..., c].size
        z = (a[..., c].mean() - b[..., c].mean()) / np.sqrt((va[..., c].sum() + vb[..., c].sum()) / n ** 2)
        assert abs(z) < 4.0, (c, z)
    assert np.median(va) < 0.3 * np.median(vb)


def test_quad_light_converges_as_fast_as_a_sphere_light_of_the_same_power(quad_nee):
    """The quad (area 0.25, emitting 17 from both sides) against a sphere of radius 0.1 with the
    same power, where the quad was: relative variance per sample within 1.5x (measured 1.10x)."""
    d = cornell(width=32, height=32, spp=256, sampler="random")
    d["objects"] = [o for o in d["objects"] if o["type"] != "triangle"]
    d["objects"].append({"type": "sphere", "center": [0, 0.85, 0], "radius": 0.1, "material": {
        "type": "diffuse", "albedo": 0, "emission": 17 * 2 * 0.25 / (4 * np.pi * 0.1 ** 2)}})
    sphere = render(parse_scene(d))

    def rel_var(film):
        return np.mean(film.variance_of_mean() / (film.image() ** 2 + 0.01))

    assert rel_var(quad_nee) < 1.5 * rel_var(sphere), (rel_var(quad_nee), rel_var(sphere))
