"""The thin lens (issue 18): a pinhole by default (the same bits), the focal plane as sharp as the
pinhole's image, and the defocus blur's diameter 2 a |z - f| / z on the focal plane.

The scene: an emissive half-plane (a large triangle whose edge runs along x = 0) at depth Z,
black behind it, seen straight on: the image of its edge is the lens's edge spread function."""
import math

import numpy as np
import pytest

from tests.helpers import render
from tracer import compile_scene, parse_scene
from tracer.kernels import codes

Z = 4.0
WIDTH, HEIGHT, FOV = 64, 8, 60.0
EDGE = {"type": "triangle", "vertices": [[0, -100, -Z], [0, 100, -Z], [-100, 0, -Z]],
        "material": {"type": "diffuse", "albedo": 0.0, "emission": 1.0}}


def edge_scene(spp=64, **camera):
    return parse_scene({"camera": {"fov": FOV, **camera}, "objects": [EDGE],
                        "render": {"width": WIDTH, "height": HEIGHT, "spp": spp, "integrator": "path"}})


def disk_esf(x, rho):
    """The part of a uniform disk of radius rho centred at x that lies at abscissa < 0: a
    defocused edge whose bright side is x < 0, seen at x."""
    s = np.clip(x / rho, -1.0, 1.0)
    return (np.arccos(s) - s * np.sqrt(1.0 - s * s)) / math.pi


def test_pinhole_is_the_default_and_leaves_the_lens_out():
    plain = compile_scene(edge_scene())
    zero = compile_scene(edge_scene(aperture_radius=0.0, focus_distance=2.0))
    assert not plain.features.thin_lens and plain.features == zero.features
    lens = compile_scene(edge_scene(aperture_radius=0.1))
    assert lens.features.thin_lens
    assert lens.fparams[codes.P_FOCUS] == 1.0  # |look_at - position| of the default camera

def test_the_focal_plane_is_as_sharp_as_the_pinhole():
    """Focused on the emitter's plane, every lens ray through a pixel point meets the plane where
    the pinhole ray does: the same image, up to rounding at the edge."""
    spp = 32
    pinhole = render(edge_scene(spp=spp)).image()
    lens = render(edge_scene(spp=spp, aperture_radius=0.5, focus_distance=Z)).image()
    assert 0.0 < pinhole.mean() < 1.0
    assert np.abs(lens - pinhole).max() <= 2.0 / spp
    # The pinhole's edge is one pixel wide: columns left of it are 1, right of it 0.
    assert np.array_equal(pinhole[:, :31], np.ones_like(pinhole[:, :31]))
    assert np.array_equal(pinhole[:, 33:], np.zeros_like(pinhole[:, 33:]))


def test_defocus_blur_diameter_matches_the_thin_lens_formula():
    aperture, focus = 0.6, 2.0
    tan_half = math.tan(math.radians(FOV) / 2)
    # On the focal plane the point at depth Z spreads over a disk of diameter
    # 2 a |Z - f| / Z; in pixels (the focal plane's half-width f tan(fov/2) is WIDTH / 2 pixels):
    rho = aperture * abs(Z - focus) / Z / (focus * tan_half) * (WIDTH / 2)
    img = render(edge_scene(spp=256, aperture_radius=aperture, focus_distance=focus)).image()
    profile = img[..., 0].mean(axis=0)
    x = np.arange(WIDTH) + 0.5 - WIDTH / 2  # pixel centres, the edge at 0

    def model(r):  # the disk's edge spread, box-filtered over each pixel
        sub = (np.arange(16) + 0.5) / 16 - 0.5
        return disk_esf(x[:, None] + sub[None, :], r).mean(axis=1)

    radii = np.linspace(0.5 * rho, 1.5 * rho, 401)
    sse = [float(((profile - model(r)) ** 2).sum()) for r in radii]
    fitted = radii[int(np.argmin(sse))]
    assert fitted == pytest.approx(rho, rel=0.03), (fitted, rho)
    pinhole_sse = float(((profile - model(1e-6)) ** 2).sum())
    assert min(sse) < 0.01 * pinhole_sse
