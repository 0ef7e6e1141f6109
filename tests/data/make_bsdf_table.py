"""Write tests/data/bsdf_mitsuba_table.npz: Mitsuba 3's BSDF eval and pdf for a table of
directions and parameters, so tests/tracer/test_bsdfs.py checks our BSDFs against Mitsuba
without needing it installed.

  pip install mitsuba==3.9.1 && python tests/data/make_bsdf_table.py

Mitsuba's convention: si.wi points to the viewer (our wo), eval's wo is the scattered direction
(our wi); eval returns f |cos(wi)|. The rough dielectric's wi may lie below the surface (the ray
arrives from inside); our frame puts the arriving side on +z, so the test flips both directions
and inverts eta there.
"""
from pathlib import Path

import mitsuba as mi
import numpy as np

mi.set_variant("scalar_rgb")
OUT = Path(__file__).with_name("bsdf_mitsuba_table.npz")
METALS = {"Au": ([0.143036, 0.375307, 1.44205], [3.983, 2.38556, 1.60336]),
          "Cu": ([0.201005, 0.92375, 1.10222], [3.91326, 2.45305, 2.14209]),
          "none": ([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])}
CONDUCTOR_ALPHAS = (0.02, 0.25, 0.7, 1.0)
DIELECTRIC_ALPHAS = (0.05, 0.15, 0.5, 1.0)
DIELECTRIC_IORS = (1.5, 1.01, 3.0)
PAIRS = 48


def directions(rng, n, upper_only):
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    if upper_only:
        v[:, 2] = np.abs(v[:, 2])
    return v


def evaluate(bsdf, wi, wo):
    si = mi.SurfaceInteraction3f()
    si.wi = mi.Vector3f(*wi)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    ctx = mi.BSDFContext()
    value = bsdf.eval(ctx, si, mi.Vector3f(*wo))
    return [float(value[0]), float(value[1]), float(value[2])], float(bsdf.pdf(ctx, si, mi.Vector3f(*wo)))


def main():
    rng = np.random.default_rng(17)
    rows = {"conductor": [], "dielectric": []}
    for name, (eta, k) in METALS.items():
        for alpha in CONDUCTOR_ALPHAS:
            bsdf = mi.load_dict({"type": "roughconductor", "distribution": "ggx", "alpha": alpha,
                                 "sample_visible": True, "eta": {"type": "rgb", "value": eta},
                                 "k": {"type": "rgb", "value": k}})
            for wo, wi in zip(directions(rng, PAIRS, True), directions(rng, PAIRS, True)):
                f, pdf = evaluate(bsdf, wo, wi)
                rows["conductor"].append([alpha, *eta, *k, *wo, *wi, *f, pdf])
    for ior in DIELECTRIC_IORS:
        for alpha in DIELECTRIC_ALPHAS:
            bsdf = mi.load_dict({"type": "roughdielectric", "distribution": "ggx", "alpha": alpha,
                                 "sample_visible": True, "int_ior": ior, "ext_ior": 1.0})
            wos, wis = directions(rng, PAIRS, False), directions(rng, PAIRS, False)
            # Half the pairs near the specular directions, where the lobes are not ~0.
            for j in range(PAIRS // 2):
                wo = wos[j]
                r = np.array([-wo[0], -wo[1], wo[2]]) + 0.3 * alpha * rng.normal(size=3)
                t = -wo + 0.3 * alpha * rng.normal(size=3)
                wis[j] = (r if j % 2 else t) / np.linalg.norm(r if j % 2 else t)
            for wo, wi in zip(wos, wis):
                f, pdf = evaluate(bsdf, wo, wi)
                rows["dielectric"].append([alpha, ior, *wo, *wi, f[0], pdf])
    np.savez(OUT, conductor=np.array(rows["conductor"]), dielectric=np.array(rows["dielectric"]))
    print(OUT, {k: len(v) for k, v in rows.items()})


if __name__ == "__main__":
    main()
