"""Stiff and extreme cases, each a function returning Results with its tolerance and what was
measured. tests/tracer/test_stability.py asserts them; bench/stability_report.py writes them to
docs/stability.md (with the slow sweeps the default test run leaves out)."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import mpmath
import numpy as np

from tests.helpers import furnace, render, scene
from tracer import SceneError, compile_scene, parse_scene, render_tile, replay
from tracer.kernels.bsdf import fresnel_exact, fresnel_schlick
from tracer.kernels.codes import SAMPLER_HALTON, SAMPLER_RANDOM
from tracer.kernels.sampling import pixel_key, radical_inverse, sample_dim, sample_key, seed_key
from tracer.kernels.shapes import plane_distance, sphere_roots

ROOM = Path(__file__).resolve().parents[1] / "tracer" / "scenes" / "smallpaint.json"


@dataclass
class Result:
    case: str
    expected: str
    measured: str
    passed: bool


def _first_error(data) -> str:
    """The first validation error of a scene, or "accepted"."""
    try:
        parse_scene(data)
        return "accepted"
    except SceneError as err:
        return err.errors[0]


def _unit(v):
    v = np.asarray(v, float)
    return tuple(v / np.linalg.norm(v))


# 1 ----------------------------------------------------------------------------------------------
def large_sphere(n_rays: int = 200) -> list[Result]:
    """Radius 1e6, origin 1 unit off the surface, oblique rays: hit distance vs mpmath."""
    mpmath.mp.dps = 50
    rng = np.random.default_rng(1)
    r, center = 1e6, (0.0, 0.0, 0.0)
    worst = 0.0
    for _ in range(n_rays):
        n = _unit(rng.normal(size=3))
        o = tuple(np.array(n) * (r + 1.0))
        # Aim inward, up to 60 degrees off the inward normal (hits the near side).
        d = _unit(-np.array(n) + 0.8 * np.array(_unit(rng.normal(size=3))) * rng.random())
        t0, _ = sphere_roots(*center, r, o, d)
        mo = [mpmath.mpf(x) for x in o]
        md = [mpmath.mpf(x) for x in d]
        b = sum(a * c for a, c in zip(mo, md))
        c = sum(a * a for a in mo) - mpmath.mpf(r) ** 2
        dd = sum(a * a for a in md)
        exact = (-b - mpmath.sqrt(b * b - dd * c)) / dd
        worst = max(worst, float(abs((mpmath.mpf(t0) - exact) / exact)))
    return [Result("1. large sphere r=1e6, origin 1 off the surface", "relative error <= 1e-9",
                   f"worst relative error {worst:.2e} over {n_rays} oblique rays", worst <= 1e-9)]


# 2 ----------------------------------------------------------------------------------------------
def small_far_sphere(n_rays: int = 2000) -> list[Result]:
    """Distance/radius = 1e9: every ray aimed within half a radius of the centre hits."""
    rng = np.random.default_rng(2)
    radius, dist = 1.0, 1e9
    center = np.array([0.0, 0.0, -dist])
    misses = 0
    for _ in range(n_rays):
        offset = rng.normal(size=3)
        offset[2] = 0
        offset *= 0.5 * radius * rng.random() / np.linalg.norm(offset)
        d = _unit(center + offset)
        t0, _ = sphere_roots(*center, radius, (0.0, 0.0, 0.0), d)
        misses += not (math.isfinite(t0) and abs(t0 - dist) < 2 * radius)
    naive = 0
    for _ in range(200):  # the textbook discriminant b^2 - c for comparison
        offset = rng.normal(size=3)
        offset[2] = 0
        offset *= 0.5 * radius * rng.random() / np.linalg.norm(offset)
        d = np.array(_unit(center + offset))
        f = -center
        b = f @ d
        naive += (b * b - (f @ f - radius * radius)) < 0
    return [Result("2. small far sphere, distance/radius 1e9", "0 misses",
                   f"{misses} misses of {n_rays} (textbook discriminant: {naive} of 200 missed)",
                   misses == 0)]


# 3 ----------------------------------------------------------------------------------------------
def _room(transform, w=32, h=32, spp=32, **render_opts) -> dict:
    d = json.loads(ROOM.read_text())
    d["render"] = {"width": w, "height": h, "spp": spp, "sampler": "random", **render_opts}

    def pt(p):
        return [float(v) for v in transform(np.array(p, float))]

    cam = d["camera"]
    cam["position"], cam["look_at"] = pt(cam["position"]), pt(cam["look_at"])
    scale = float(np.linalg.norm(transform(np.array([1.0, 0, 0])) - transform(np.zeros(3))))
    for o in d["objects"]:
        if o["type"] == "sphere":
            o["center"], o["radius"] = pt(o["center"]), o["radius"] * scale
        else:
            o["point"] = pt(o["point"])
    return d


def _z_agreement(a, b) -> tuple[float, float]:
    """(fraction of pixel-channels with |z| > 4, mean relative difference) of two films."""
    ia, ib = a.image(), b.image()
    var = a.variance_of_mean() + b.variance_of_mean()
    z = np.abs(ia - ib) / np.sqrt(np.maximum(var, 1e-30))
    return float(np.mean(z > 4.0)), float(abs(ia.mean() / ib.mean() - 1.0))


def scale_invariance(spp: int = 32, size: int = 32) -> list[Result]:
    base = render(parse_scene(_room(lambda p: p, size, size, spp)))
    out = []
    for label, tf in (("scaled 1e-4", lambda p: p * 1e-4), ("scaled 1e4", lambda p: p * 1e4),
                      ("scaled 1e8", lambda p: p * 1e8),
                      ("translated 1e6", lambda p: p + np.array([1e6, -1e6, 1e6]))):
        film = render(parse_scene(_room(tf, size, size, spp)))
        frac, rel = _z_agreement(film, base)
        out.append(Result(f"3. smallpaint room {label}",
                          "per-pixel |z| > 4 in <= 1% of pixels; mean within 1%",
                          f"|z| > 4 in {100 * frac:.2f}%; mean differs by {100 * rel:.3f}%",
                          frac <= 0.01 and rel <= 0.01))
    return out


# 4 ----------------------------------------------------------------------------------------------
def giant_sphere_walls(spp: int = 32, size: int = 32) -> list[Result]:
    """smallpt-style: walls as spheres of radius 1e5, against the same room with planes."""
    planes = _room(lambda p: p, size, size, spp)
    spheres = _room(lambda p: p, size, size, spp)
    big = 1e5
    walls = []
    for o in spheres["objects"]:
        if o["type"] == "plane":
            n = np.array(o["normal"], float)
            n /= np.linalg.norm(n)
            c = np.array(o["point"], float) - n * big
            walls.append({"type": "sphere", "center": list(c), "radius": big, "material": o["material"]})
        else:
            walls.append(o)
    # A plane far outside the walls (never reached: the giant spheres close the room) gives the
    # sphere room the plane room's feature set, so both render with one kernel.
    walls.append({"type": "plane", "point": [0, -1e7, 0], "normal": [0, 1, 0],
                  "material": spheres["objects"][0]["material"]})
    spheres["objects"] = walls
    a = render(parse_scene(spheres))
    b = render(parse_scene(planes))
    frac, rel = _z_agreement(a, b)
    dark = float(np.mean(a.image().max(axis=2) < 1e-3))  # acne shows as black speckles
    return [Result("4. giant-sphere walls (radius 1e5)",
                   "agrees with the plane room: |z| > 4 in <= 1%, mean within 1%, no black pixels",
                   f"|z| > 4 in {100 * frac:.2f}%; mean differs by {100 * rel:.3f}%; "
                   f"black pixels {100 * dark:.2f}%", frac <= 0.01 and rel <= 0.01 and dark == 0.0)]


# 5 ----------------------------------------------------------------------------------------------
LE = [2.0, 3.0, 5.0]
EMITTER = {"type": "diffuse", "albedo": 0.0, "emission": LE}


def _in_emitter(objects, spp=16, camera=None):
    return scene([{"type": "sphere", "center": [0, 0, 0], "radius": 50.0, "material": EMITTER},
                  *objects], spp=spp, camera=camera)


def dielectrics() -> list[Result]:
    out = []
    f = render(_in_emitter([{"type": "sphere", "center": [0, 0, -4], "radius": 1.5,
                             "material": {"type": "glass", "ior": 1.0}}]))
    err = float(np.max(np.abs(f.image() / LE - 1)))
    var = float(f.variance_of_mean().max())
    out.append(Result("5a. glass of ior 1 in a uniform emitter", "image = Le exactly, variance 0",
                      f"max relative error {err:.1e}, max variance {var:.1e}", err < 1e-12 and var < 1e-20))
    for ior in (1.5, 10.0, 100.0):
        for fresnel in ("exact", "schlick"):
            f = render(_in_emitter([{"type": "sphere", "center": [0, 0, -4], "radius": 1.5,
                                     "material": {"type": "glass", "ior": ior, "fresnel": fresnel}}]))
            img = f.image()
            err = float(np.max(np.abs(img / LE - 1)))
            out.append(Result(f"5b. glass ior {ior:g} ({fresnel}) in a uniform emitter: energy",
                              "finite; image = Le (no energy lost or made, TIR included) to 1e-9",
                              f"max relative error {err:.1e}, invalid samples {f.invalid}",
                              bool(np.isfinite(img).all()) and err < 1e-9 and f.invalid == 0))
    f = render(_in_emitter([{"type": "sphere", "center": [0, 0, 0], "radius": 2.0,
                             "material": {"type": "glass", "ior": 1.5}}]))
    err = float(np.max(np.abs(f.image() / (np.array(LE) * 1.5 ** 2) - 1)))
    out.append(Result("5c. camera inside a glass sphere (ior 1.5)",
                      "radiance n^2 Le = 2.25 Le (radiance in a medium of index n)",
                      f"max relative error {err:.1e}", err < 1e-9))
    worst = 0.0
    finite = True
    for cos_i in (0.0, 1e-300, 1e-17, 1e-8, 1e-3):
        for eta in (1 / 1.5, 1.5, 1 / 100.0):
            for fn in (fresnel_exact, fresnel_schlick):
                fr, ct = fn(cos_i, eta)
                finite &= math.isfinite(fr) and 0.0 <= fr <= 1.0 and math.isfinite(ct)
                if eta < 1:
                    worst = max(worst, 1.0 - fr if cos_i < 1e-8 else 0.0)
    out.append(Result("5d. grazing incidence (cos down to 0 and 1e-300)",
                      "F finite in [0, 1], F -> 1 at grazing", f"finite {finite}, 1 - F at cos<=1e-8: {worst:.1e}",
                      finite and worst < 1e-6))
    rejected = _first_error({"materials": {"g": {"type": "glass", "ior": 0}}})
    out.append(Result("5e. ior <= 0", "rejected at load, naming the field", rejected,
                      rejected.startswith("materials.g.ior: must be > 0")))
    return out


# 6 ----------------------------------------------------------------------------------------------
def stiff_furnace(spp: int = 16, size: int = 8, rel_tol: float = 0.05) -> list[Result]:
    """Albedo 0.999: paths of ~1000 bounces, per-sample sd ~ mean, so a 1% check needs ~10^5
    samples: the default run checks 5% and a z-test, the slow sweep 1%."""
    rho, le = 0.999, 1.0
    sc = furnace(rho, emission=le, sampler="random", spp=spp, width=size, height=size)
    f = render(sc)
    mean = float(f.image().mean())
    expected = le / (1 - rho)
    n = f.state.count[..., None]
    per_sample_sd = float(np.sqrt(np.mean(f.state.sum_sq / n - f.image() ** 2)))
    # Channels of a grey furnace are the same samples: no sqrt(3) from averaging them.
    sigma = float(np.sqrt(f.variance_of_mean().mean() / (size * size)))
    z = (mean - expected) / sigma
    out = [Result(f"6a. furnace albedo 0.999, throughput roulette, {size * size * spp} samples",
                  f"mean = Le/(1-rho) = 1000 within {100 * rel_tol:g}% and |z| < 4; per-sample "
                  "sd/mean <= 1.5 (geometric path length)",
                  f"mean {mean:.2f} ({100 * (mean / expected - 1):+.2f}%, z = {z:+.2f}, sigma "
                  f"{100 * sigma / expected:.2f}%), per-sample sd/mean {per_sample_sd / mean:.2f}",
                  abs(mean / expected - 1) < rel_tol and abs(z) < 4 and per_sample_sd / mean <= 1.5)]
    warn = compile_scene(furnace(0.96, russian_roulette={"mode": "fixed"})).warnings
    ok_warn = compile_scene(furnace(0.9, russian_roulette={"mode": "fixed"})).warnings
    out.append(Result("6b. fixed roulette (survival 0.9) above albedo 0.949",
                      "a warning: infinite variance for albedo > sqrt(0.9) = 0.949; none at 0.9",
                      (warn[0][:90] + "...") if warn else "no warning", bool(warn) and not ok_warn))
    return out


# 7 ----------------------------------------------------------------------------------------------
def emission_extremes() -> list[Result]:
    out = []
    room = json.loads(ROOM.read_text())
    room["render"] = {"width": 16, "height": 16, "spp": 8}
    room["materials"]["lamp"]["emission"] = 0
    img = render(parse_scene(room)).image()
    out.append(Result("7a. emission 0 everywhere", "image exactly 0", f"max {img.max():g}",
                      bool(np.all(img == 0.0))))
    room["materials"]["lamp"]["emission"] = 1e30
    f = render(parse_scene(room))
    s = f.state
    finite = all(bool(np.isfinite(a).all()) for a in (s.sum_a, s.sum_b, s.sum_sq, f.image()))
    out.append(Result("7b. emission 1e30", "finite image and finite second moments",
                      f"finite {finite}, max {f.image().max():.3g}, max sum of squares {s.sum_sq.max():.3g}",
                      finite and f.invalid == 0))
    room["materials"]["lamp"]["emission"] = 1e300
    msg = _first_error(room)
    out.append(Result("7c. emission 1e300", "rejected with a clear message", msg,
                      msg.startswith("materials.lamp.emission: emission must be <= 1e+100")))
    return out


# 8 ----------------------------------------------------------------------------------------------
DEGENERATE = [
    ({"objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 0, "material": {"type": "diffuse"}}]},
     "objects[0].radius"),
    ({"objects": [{"type": "sphere", "center": [0, 0, 0], "radius": -2, "material": {"type": "diffuse"}}]},
     "objects[0].radius"),
    ({"objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 0], "material": {"type": "diffuse"}}]},
     "objects[0].normal"),
    ('{"objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, NaN, 1], "material": {"type": "diffuse"}}]}',
     "objects[0].normal[1]"),
    ('{"camera": {"fov": Infinity}}', "camera.fov"),
    ({"camera": {"position": [1, 2, 3], "look_at": [1, 2, 3]}}, "camera.look_at"),
    ({"camera": {"up": [0, 0, -1]}}, "camera.up"),
    ({"camera": {"fov": 0}}, "camera.fov"), ({"camera": {"fov": 180}}, "camera.fov"),
    ({"render": {"width": 0}}, "render.width"), ({"render": {"height": -1}}, "render.height"),
    ({"render": {"spp": 0}}, "render.spp"),
]


def degenerate_input() -> list[Result]:
    failures = []
    for data, fld in DEGENERATE:
        try:
            parse_scene(data)
            failures.append(f"{fld} accepted")
        except SceneError as err:
            if not any(e.startswith(fld) for e in err.errors):
                failures.append(f"{fld}: {err.errors}")
    return [Result("8. degenerate input", f"all {len(DEGENERATE)} rejected at load, naming the field",
                   "; ".join(failures) or f"{len(DEGENERATE)} of {len(DEGENERATE)} rejected with their field",
                   not failures)]


# 9 ----------------------------------------------------------------------------------------------
def parallel_and_on_surface() -> list[Result]:
    t = plane_distance(0.0, 1.0, 0.0, 0.0, (0.0, 1.0, 0.0), (1.0, 0.0, 0.0))
    t_on = plane_distance(0.0, 1.0, 0.0, 0.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    diffuse = {"type": "diffuse", "albedo": 0.5}
    lamp = {"type": "diffuse", "albedo": 0.0, "emission": 1.0}
    # The camera sits exactly on the floor plane and on a sphere, looking along the floor.
    sc = scene([{"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0], "material": diffuse},
                {"type": "sphere", "center": [0, 1, 0], "radius": 1.0, "material": diffuse},
                {"type": "sphere", "center": [0, 0, -10], "radius": 3.0, "material": lamp},
                # A mirror and a glass sphere give the scene the room's feature set (one kernel
                # for both); what is checked is the plane and the sphere the camera sits on.
                {"type": "sphere", "center": [4, 1, -8], "radius": 1.0, "material": {"type": "mirror"}},
                {"type": "sphere", "center": [-4, 1, -8], "radius": 1.0, "material": {"type": "glass"}}],
               camera={"position": [0, 0, 0], "look_at": [0, 0, -1]}, spp=8)
    f = render(sc)
    ok = math.isinf(t) and math.isinf(t_on) and f.invalid == 0 and bool(np.isfinite(f.image()).all())
    return [Result("9. rays parallel to a plane; rays starting on a surface",
                   "no NaN, no self-hit (parallel and on-plane rays miss the plane)",
                   f"parallel t={t}, on-plane t={t_on}, invalid samples {f.invalid}", ok)]


# 10 ---------------------------------------------------------------------------------------------
def lecture_halton_next(value: float, inv_base: float) -> float:
    """smallpaint's incremental Halton step (float arithmetic with its 1e-7 guard), for contrast."""
    r = 1.0 - value - 0.0000001
    if inv_base < r:
        return value + inv_base
    h = inv_base
    hh = h
    while h >= r:
        hh = h
        h *= inv_base
    return value + hh + h - 1.0


def long_sequences(n: int = 4096) -> list[Result]:
    out = []
    sk = np.uint64(seed_key(3))
    for name, sampler in (("random", SAMPLER_RANDOM), ("halton", SAMPLER_HALTON)):
        lo, hi, means = 1.0, 0.0, []
        for start in (0, 2**23 - 8, 2**31, 2**32 - n):
            u = np.array([[sample_dim(sampler, np.uint64(pixel_key(sk, p)), np.uint64(
                sample_key(np.uint64(pixel_key(sk, p)), s)), s, dim) for dim in (0, 1, 7)]
                for p in range(64) for s in range(start, start + n // 64)])
            lo, hi = min(lo, u.min()), max(hi, u.max())
            means.append(u.mean())
        worst = max(abs(m - 0.5) for m in means)
        out.append(Result(f"10. {name} samples at indices up to 2^32",
                          "in [0, 1); mean 0.5 within 4 sigma (0.011)",
                          f"min {lo:.3g}, max {hi:.17g}, worst |mean - 0.5| {worst:.4f}",
                          lo >= 0.0 and hi < 1.0 and worst < 4 * math.sqrt(1 / 12 / (3 * n))))
    # The lecture's incremental Halton in base 2, run to 2^23 + 1024, against the radical inverse.
    value, inv, drift_at, worst = 0.0, 0.5, None, 0.0
    for i in range(1, 2**23 + 1024):
        value = lecture_halton_next(value, inv)
        if i >= 2**23 - 1024:
            err = abs(value - radical_inverse(2, i))
            worst = max(worst, err)
            if drift_at is None and not (0.0 <= value < 1.0):
                drift_at = i
    out.append(Result("10b. the lecture's incremental Halton (for contrast)",
                      "drifts at index ~2^23; ours is exact digit reversal",
                      f"left [0, 1) first at index {drift_at} (2^23 = {2**23}); max error near 2^23: {worst:.2e}",
                      drift_at is not None))
    return out


# 11 ---------------------------------------------------------------------------------------------
def output_hygiene() -> list[Result]:
    sc = parse_scene(json.loads(ROOM.read_text()) | {"render": {"width": 16, "height": 16, "spp": 8}})
    compiled = compile_scene(sc)
    # Poison the light with NaN behind validation's back, as a kernel bug would.
    compiled.materials[2][compiled.geometry[1][-1]] = (np.nan, 1.0, -1.0)
    f = render_tile(compiled, 0, 0, 16, 16, 0, 8)
    s = f.state
    clean = all(bool(np.isfinite(a).all() and (a >= 0).all()) for a in (s.sum_a, s.sum_b, s.sum_sq))
    x, y, smp = f.invalid_samples[0]
    rep = replay(compiled, x, y, smp)
    replay_invalid = not all(np.isfinite(rep.radiance))
    return [Result("11. invalid samples", "dropped, counted, never written; first ones replayable by "
                   "(pixel, sample)", f"{f.invalid} invalid of {16 * 16 * 8}, film clean {clean}, "
                   f"recorded {len(f.invalid_samples)}, replay of ({x}, {y}) sample {smp} gives "
                   f"{rep.radiance} over {len(rep.vertices)} vertices",
                   f.invalid > 0 and clean and len(f.invalid_samples) == 8 and replay_invalid)]


from tests import stability_materials  # noqa: E402 (it reads Result and _z_agreement from here)

FAST_CASES = [large_sphere, small_far_sphere, scale_invariance, giant_sphere_walls, dielectrics,
              stiff_furnace, emission_extremes, degenerate_input, parallel_and_on_surface,
              long_sequences, output_hygiene, *stability_materials.CASES]


def slow_cases():
    """The report's bigger sweeps: more rays, pixels and samples."""
    return [lambda: large_sphere(5000), lambda: small_far_sphere(100000),
            lambda: scale_invariance(spp=128, size=64), lambda: giant_sphere_walls(spp=128, size=64),
            lambda: stiff_furnace(spp=64, size=48, rel_tol=0.01)]


# Issue 18: the thin lens and the environment ------------------------------------------------------
LENS_EDGE = {"type": "triangle", "vertices": [[0, -100, -4], [0, 100, -4], [-100, 0, -4]],
             "material": {"type": "diffuse", "albedo": 0.0, "emission": 1.0}}


def _lens_image(spp=16, **camera):
    f = render(parse_scene({"camera": {"fov": 60, **camera}, "objects": [LENS_EDGE],
                            "render": {"width": 32, "height": 4, "spp": spp, "integrator": "path"}}))
    return f.image(), f.invalid


def thin_lens_extremes() -> list[Result]:
    """Apertures of 1e-12 and 1e6, focus distances of 1e-4 and 1e8 (an edge at depth 4)."""
    pin, _ = _lens_image()
    out = []
    for camera, rule, check in [
            ({"aperture_radius": 1e-12}, "the pinhole's image within 2/spp",
             lambda img: np.abs(img - pin).max() <= 2 / 16),
            ({"aperture_radius": 1e6, "focus_distance": 2.0}, "finite, in [0, 1] (all blur)",
             lambda img: img.max() <= 1.0),
            ({"aperture_radius": 1e-3, "focus_distance": 1e-4},
             "blur radius 277 px: the edge's spread is flat here, the image mean 1/2 within 0.04",
             lambda img: abs(img.mean() - 0.5) < 0.04),
            ({"aperture_radius": 1e-2, "focus_distance": 1e8}, "blur 0.07 px: the pinhole's within 0.3",
             lambda img: np.abs(img - pin).max() < 0.3)]:
        img, invalid = _lens_image(**camera)
        ok = bool(np.isfinite(img).all() and img.min() >= 0.0 and invalid == 0 and check(img))
        out.append(Result(f"thin lens {camera}", rule + ", no invalid samples",
                          f"mean {img.mean():.4f}, |img - pinhole| max {np.abs(img - pin).max():.3f}, "
                          f"invalid {invalid}", ok))
    return out


def camera_inside_glass_under_a_sky() -> list[Result]:
    """A constant sky L seen through a glass sphere (ior 1.5): from outside every sample is L
    (entering scales radiance by 1/n^2, leaving by n^2); from inside n^2 L (radiance in a medium
    of index n is n^2 times the outside's). Fresnel splits paths by sampling, not weight, so
    each sample is exact up to rounding."""
    glass = {"type": "glass", "ior": 1.5}
    out = []
    for name, camera, expected in [("outside", {"position": [0, 0, 3], "look_at": [0, 0, 0], "fov": 30}, 1.0),
                                   ("inside", {"position": [0.2, 0.1, 0], "look_at": [0, 0, -1]}, 2.25)]:
        f = render(parse_scene({"camera": camera, "environment": {"radiance": [0.5, 1.0, 2.0]},
                                "objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 1.0,
                                             "material": glass}],
                                "render": {"width": 8, "height": 8, "spp": 8}}))
        want = expected * np.array([0.5, 1.0, 2.0])
        err = float(np.abs(f.image() / want - 1.0).max())
        out.append(Result(f"camera {name} a glass sphere under a constant sky",
                          f"every pixel {expected:g} L within 1e-9", f"max rel. error {err:.1e}, "
                          f"invalid {f.invalid}", err < 1e-9 and f.invalid == 0))
    return out


FAST_CASES += [thin_lens_extremes, camera_inside_glass_under_a_sky]
