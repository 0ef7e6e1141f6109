"""Stiff and extreme cases of conductors, rough glass and textures, in the form of
tests/stability_cases.py (which lists them). Every scene here carries the same far-away pads
(outside the closed emitter, never reached), so all of them compile one kernel variant: the
one of tests/tracer/test_materials_render.py and the example course's metals
(examples/course/oscar.json), which the pads' plane completes."""
from __future__ import annotations

import numpy as np

from tests.helpers import render, scene
from tracer import parse_scene

LE = [2.0, 3.0, 5.0]
WHITE_METAL = {"type": "conductor", "eta": 0.0, "k": 1.0}  # Mitsuba's "none": F = 1
GOLD = {"type": "conductor", "preset": "gold"}
# Spheres beyond the closed emitter: they only make every case the same feature set.
PADS = [{"type": "sphere", "center": [1000.0 + 10 * i, 0, 0], "radius": 1.0, "material": m}
        for i, m in enumerate([{"type": "conductor", "roughness": 0.5},
                               {"type": "glass", "roughness": 0.5}, {"type": "glass"},
                               {"type": "diffuse", "albedo": {"texture": "checkerboard"}}])]
#: A plane far below the closed emitter (radius 50, scaled with it): never reached either.
PAD_PLANE = {"type": "plane", "point": [0, -1e4, 0], "normal": [0, 1, 0],
             "material": {"type": "diffuse", "albedo": 0.5}}
NARROW = {"position": [0, 0, 0], "look_at": [0, 0, -1], "fov": 1.0}


def _result():
    from tests.stability_cases import Result
    return Result


def _enclosed(objects, enclosure=None, spp=32, size=16, camera=None, scale=1.0):
    """objects inside a closed emitting sphere of radius 50 (scaled by scale, with the camera)."""
    enc = enclosure or {"type": "diffuse", "albedo": 0.0, "emission": LE}
    objs = [{"type": "sphere", "center": [0, 0, 0], "radius": 50.0, "material": enc}, *objects, *PADS,
            PAD_PLANE]
    data = scene(objs, camera=camera, width=size, height=size, spp=spp, sampler="random")
    d = data.model_dump(mode="json", exclude_none=True)
    for o in d["objects"]:
        if o["type"] == "plane":
            o["point"] = [c * scale for c in o["point"]]
            continue
        o["center"] = [c * scale for c in o["center"]]
        o["radius"] *= scale
    if camera:
        d["camera"]["position"] = [c * scale for c in d["camera"]["position"]]
        d["camera"]["look_at"] = [c * scale for c in d["camera"]["look_at"]]
    return parse_scene(d)


def directional_albedo(alpha: float) -> float:
    """E(wo = normal) of a white GGX conductor by quadrature of its eval (equal to Mitsuba's:
    tests/tracer/test_bsdfs.py): what single scattering keeps."""
    from tests.tracer.test_bsdfs import WHITE, _conductor_many, _sphere_grid
    dirs, dw = _sphere_grid(4096, 64, lo=0.0)
    f, _ = _conductor_many(alpha, *WHITE, np.array([0.0, 0.0, 1.0]), dirs)
    return float(f[:, 0].sum() * dw)


#: E(1) of a white roughconductor (GGX, eta 0, k 1) by Mitsuba 3.9.1 scalar_rgb: its eval summed
#: over 2048 cos-theta bins (midpoints; isotropic, so one phi). At alpha 1, D cos(h) is uniform
#: over the projected disk and half the facets reflect the normal ray below the horizon: E < 1/2.
MITSUBA_E = {0.1: 0.988255, 0.5: 0.687848, 1.0: 0.306853}


def conductor_furnace() -> list:
    """A white conductor (F = 1) in a uniform emitter, seen at normal incidence: each pixel is
    Le E(1), E the single-scattering GGX albedo (1 when smooth), the same as Mitsuba's."""
    Result = _result()
    out = []
    for alpha in (0.0, 1e-4, 0.1, 0.5, 1.0):
        m = dict(WHITE_METAL, roughness=alpha)
        f = render(_enclosed([{"type": "sphere", "center": [0, 0, -4], "radius": 1.5, "material": m}],
                             camera=NARROW))
        img = f.image() / np.array(LE)
        e = 1.0 if alpha <= 1e-4 else directional_albedo(alpha)
        if alpha in MITSUBA_E and abs(e / MITSUBA_E[alpha] - 1.0) > 1e-3:
            out.append(Result(f"17a. GGX albedo E(1) at alpha {alpha:g}", f"Mitsuba's {MITSUBA_E[alpha]}",
                              f"{e:.6f}", False))
        # The standard error of the red channel's mean over the pixels, in units of Le (the three
        # channels of a white metal's sample are one number times Le: one channel says it all).
        red = img[:, :, 0]
        se = float(np.sqrt(f.variance_of_mean()[:, :, 0].sum()) / LE[0] / red.size)
        z = float((red.mean() - e) / max(se, 1e-300))
        ok = (np.isfinite(img).all() and f.invalid == 0 and np.allclose(img, img[:, :, :1], rtol=1e-12)
              and (abs(red.mean() - e) < 1e-9 or abs(z) < 4.0))
        out.append(Result(f"17a. white conductor, roughness {alpha:g}, in a uniform emitter",
                          f"image = Le x E(1) = {e:.5f} Le (single-scattering GGX albedo): |z| < 4",
                          f"mean {red.mean():.5f} Le, z = {z:.2f} (standard error {se:.1e})", bool(ok)))
    return out


def _textured_room(scale=1.0, objects=(), spp=64):
    enc = {"type": "diffuse", "emission": 1.0, "albedo": {
        "texture": "checkerboard", "color0": 0.9, "color1": 0.1, "scale": [8, 4]}}
    cam = {"position": [0, 0, 0], "look_at": [0, 0, -1], "fov": 50.0}
    return render(_enclosed(list(objects), enclosure=enc, spp=spp, size=16, camera=cam, scale=scale))


def _z(a, b):
    from tests.stability_cases import _z_agreement
    return _z_agreement(a, b)


def near_smooth() -> list:
    """Roughness 1e-4 renders what the smooth material renders (within noise, no NaN)."""
    Result = _result()
    out = []
    for label, rough, smooth in (("gold conductor", dict(GOLD, roughness=1e-4), GOLD),
                                 ("glass", {"type": "glass", "roughness": 1e-4}, {"type": "glass"})):
        films = [_textured_room(objects=[{"type": "sphere", "center": [0, 0, -4], "radius": 1.5,
                                          "material": m}]) for m in (rough, smooth)]
        frac, rel = _z(*films)
        ok = frac <= 0.01 and rel <= 0.01 and films[0].invalid == 0
        out.append(Result(f"17b. {label}: roughness 1e-4 against smooth, in a checkerboard room",
                          "|z| > 4 in <= 1% of pixel-channels, mean within 1%, no invalid samples",
                          f"|z| > 4 in {100 * frac:.2f}%; mean differs by {100 * rel:.3f}%", ok))
    return out


def rough_glass_extremes() -> list:
    """Rough glass of ior near 1 and 10, roughness up to 1, grazing views; inside rough glass
    (total internal reflection): finite, and never more than energy conservation allows."""
    Result = _result()
    out = []
    wide = {"position": [0, 0, 0], "look_at": [0, 0, -1], "fov": 90.0}
    for ior in (1.0001, 1.5, 10.0):
        for alpha in (1e-4, 0.3, 1.0):
            f = render(_enclosed([{"type": "sphere", "center": [0, 0, -3], "radius": 1.5,
                                   "material": {"type": "glass", "ior": ior, "roughness": alpha}}],
                                 camera=wide))
            img = f.image() / np.array(LE)
            worst = float(img.max())
            mean = float(img.mean())
            # Single scattering loses energy, never makes it; nearly smooth glass loses ~none.
            ok = (np.isfinite(img).all() and f.invalid == 0 and worst <= 1.02
                  and (mean > 0.99 if alpha == 1e-4 else mean > 0.5))
            out.append(Result(f"17c. rough glass ior {ior:g}, roughness {alpha:g}, grazing edges, in a "
                              f"uniform emitter", "finite; every pixel <= Le (+noise); mean > 0.5 Le "
                              "(> 0.99 Le at roughness 1e-4)",
                              f"max {worst:.4f} Le, mean {mean:.4f} Le, invalid {f.invalid}", bool(ok)))
    f = render(_enclosed([{"type": "sphere", "center": [0, 0, 0], "radius": 2.0,
                           "material": {"type": "glass", "ior": 1.5, "roughness": 0.3}}], camera=wide))
    img = f.image() / np.array(LE) / 1.5 ** 2
    out.append(Result("17d. camera inside rough glass (ior 1.5, roughness 0.3): total internal "
                      "reflection", "finite; radiance <= n^2 Le (smooth glass: exactly n^2 Le)",
                      f"mean {img.mean():.4f} n^2 Le, max {img.max():.4f}, invalid {f.invalid}",
                      bool(np.isfinite(img).all() and f.invalid == 0 and img.max() <= 1.02 and img.mean() > 0.5)))
    return out


def texture_extremes() -> list:
    """Checkerboard scales 1e-4 and 1e8, and the textured room scaled 1e-4 .. 1e8."""
    Result = _result()
    out = []
    for s, expected in ((1e-4, 1.0 / (1.0 - 0.1)), (1e8, 1.0 / (1.0 - 0.5))):
        enc = {"type": "diffuse", "emission": 1.0, "albedo": {
            "texture": "checkerboard", "color0": 0.1, "color1": 0.9, "scale": s}}
        f = render(_enclosed([], enclosure=enc, spp=64, size=8))
        img = f.image()
        # 1e-4: every (u', v') < 1e-4, the same cell: color0 everywhere, Le / (1 - 0.1).
        # 1e8: cells far below a pixel, albedo 0.5 on average: ~Le / (1 - 0.5).
        tol = 0.01 if s < 1 else 0.05
        err = float(abs(img.mean() / expected - 1.0))
        out.append(Result(f"17e. checkerboard scale {s:g} on a furnace (emission 1)",
                          f"finite; mean = {expected:.4f} within {100 * tol:g}%",
                          f"mean {img.mean():.4f} ({100 * err:.2f}% off), invalid {f.invalid}",
                          bool(np.isfinite(img).all() and f.invalid == 0 and err < tol)))
    base = _textured_room(objects=[{"type": "sphere", "center": [0, 0, -4], "radius": 1.5,
                                    "material": dict(GOLD, roughness=0.3)}], spp=32)
    for scale in (1e-4, 1e8):
        film = _textured_room(scale, objects=[{"type": "sphere", "center": [0, 0, -4], "radius": 1.5,
                                               "material": dict(GOLD, roughness=0.3)}], spp=32)
        frac, rel = _z(film, base)
        out.append(Result(f"17f. textured room with a rough gold sphere, scaled {scale:g}",
                          "per-pixel |z| > 4 in <= 1%, mean within 1%",
                          f"|z| > 4 in {100 * frac:.2f}%; mean differs by {100 * rel:.3f}%",
                          frac <= 0.01 and rel <= 0.01))
    return out


CASES = [conductor_furnace, near_smooth, rough_glass_extremes, texture_extremes]
