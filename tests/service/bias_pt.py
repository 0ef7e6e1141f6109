"""A small numpy path tracer FOR TESTS ONLY: the right renderer and six deliberately wrong ones.

This is not paintfarm's tracer and never runs in the service. It exists so the bias test of
service/course/bias.py can be shown to catch real renderer bugs: each bug is a flag of one
vectorised path tracer (every path of every pixel advanced together), and the wrong images are
rendered by the buggy code path, never by editing pixels afterwards, except "double gamma",
whose bug IS a post-process (the sRGB curve applied to an image that is then read as linear).

Scenes: spheres and planes; diffuse, glass (exact dielectric Fresnel) and emissive spheres.
Integrator: next-event estimation of every spherical light (uniform cone sampling) combined with
cosine-weighted BSDF sampling by the power heuristic (Veach), Russian roulette from
RR_START_DEPTH on throughput.

Bugs (the flags of render(bugs=...)):
- "missing_cosine": the light-sampling term forgets the cosine at the shading point.
- "double_gamma":   the image is sRGB-encoded and then handed in as linear radiance.
- "no_mis":         light sampling and BSDF-sampled light hits both count with weight 1.
- "schlick":        Schlick's approximation with the incident cosine, also inside the glass,
                    instead of the exact dielectric Fresnel term.
- "lost_light":     the light loop stops one light short (`range(n - 1)`), while the MIS
                    weights still assume every light is sampled.
- "biased_rr":      Russian roulette kills paths but never divides survivors by the survival
                    probability.

Per pixel it returns the mean and the variance of the mean (sample variance / spp), as the film
does.
"""
from __future__ import annotations

import numpy as np

BUGS = ("missing_cosine", "double_gamma", "no_mis", "schlick", "lost_light", "biased_rr")
#: Segments per path at most.
MAX_DEPTH = 6
#: Russian roulette starts at this depth (early, so that its bias shows in a small image).
RR_START_DEPTH = 2
#: Survival probability is capped so no path lives forever.
RR_MAX_SURVIVAL = 0.95
#: Offset of secondary rays off a surface.
EPS = 1e-4

# A scene: {"camera": (pos, look_at, fov_deg), "spheres": [(center, radius, mat)],
#           "planes": [(point, normal, mat)], "materials": {name: ("diffuse", albedo) |
#           ("glass", ior) | ("light", radiance)}}
SCENES = {
    # Glass ball and a diffuse ball on a floor before a wall, a big warm light and a small cool one.
    "two_lights": {
        "camera": ((0.0, 1.0, 4.0), (0.0, 0.8, 0.0), 50.0),
        "spheres": [((-0.7, 0.7, 0.0), 0.7, "glass"), ((0.8, 0.5, 0.3), 0.5, "white"),
                    ((-1.5, 3.0, 1.0), 0.6, "warm"), ((1.8, 2.2, 0.5), 0.35, "cool")],
        "planes": [((0, 0, 0), (0, 1, 0), "grey"), ((0, 0, -1.5), (0, 0, 1), "red")],
        "materials": {"glass": ("glass", 1.5), "white": ("diffuse", (0.8, 0.8, 0.8)),
                      "grey": ("diffuse", (0.5, 0.5, 0.5)), "red": ("diffuse", (0.7, 0.2, 0.2)),
                      "warm": ("light", (6.0, 5.0, 3.5)), "cool": ("light", (4.0, 6.0, 9.0))},
    },
    # A box corner: three walls, a large glass ball in front, two lights of equal size.
    "corner": {
        "camera": ((0.3, 1.2, 4.5), (0.0, 1.0, 0.0), 45.0),
        "spheres": [((0.2, 0.9, 0.5), 0.9, "glass"), ((-1.1, 0.4, -0.6), 0.4, "green"),
                    ((-1.2, 2.6, 0.6), 0.45, "lamp1"), ((1.3, 2.4, -0.2), 0.45, "lamp2")],
        "planes": [((0, 0, 0), (0, 1, 0), "white"), ((0, 0, -1.5), (0, 0, 1), "white"),
                   ((-2.0, 0, 0), (1, 0, 0), "blue")],
        "materials": {"glass": ("glass", 1.5), "green": ("diffuse", (0.2, 0.7, 0.3)),
                      "white": ("diffuse", (0.75, 0.75, 0.75)), "blue": ("diffuse", (0.2, 0.3, 0.75)),
                      "lamp1": ("light", (8.0, 8.0, 8.0)), "lamp2": ("light", (8.0, 6.0, 4.0))},
    },
}


def _normalize(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _frame(n):
    """An orthonormal basis (t, b) around each normal n (Duff et al. 2017)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)
    bb = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return t, bb


class _Compiled:
    def __init__(self, scene: dict):
        names = list(scene["materials"])
        self.kind = np.array([{"diffuse": 0, "glass": 1, "light": 2}[scene["materials"][m][0]]
                              for m in names])
        self.albedo = np.zeros((len(names), 3))
        self.ior = np.ones(len(names))
        self.emission = np.zeros((len(names), 3))
        for i, m in enumerate(names):
            kind, value = scene["materials"][m]
            if kind == "diffuse":
                self.albedo[i] = value
            elif kind == "glass":
                self.ior[i] = value
            else:
                self.emission[i] = value
        self.sc = np.array([s[0] for s in scene["spheres"]], float)
        self.sr = np.array([s[1] for s in scene["spheres"]], float)
        self.sm = np.array([names.index(s[2]) for s in scene["spheres"]])
        self.pp = np.array([p[0] for p in scene["planes"]], float)
        self.pn = _normalize(np.array([p[1] for p in scene["planes"]], float))
        self.pm = np.array([names.index(p[2]) for p in scene["planes"]])
        self.lights = [i for i in range(len(self.sm)) if self.kind[self.sm[i]] == 2]

    def intersect(self, o, d):
        """(t, object index: spheres first then planes, or -1)."""
        n = len(o)
        best = np.full(n, np.inf)
        idx = np.full(n, -1)
        for i, (c, r) in enumerate(zip(self.sc, self.sr)):
            oc = o - c
            b = np.einsum("ij,ij->i", oc, d)
            disc = b * b - (np.einsum("ij,ij->i", oc, oc) - r * r)
            ok = disc > 0
            sq = np.sqrt(np.where(ok, disc, 0.0))
            t0, t1 = -b - sq, -b + sq
            t = np.where(t0 > EPS, t0, np.where(t1 > EPS, t1, np.inf))
            t = np.where(ok, t, np.inf)
            hit = t < best
            best[hit], idx[hit] = t[hit], i
        ns = len(self.sc)
        for j, (p, nn) in enumerate(zip(self.pp, self.pn)):
            den = d @ nn
            with np.errstate(divide="ignore", invalid="ignore"):
                t = ((p - o) @ nn) / den
            t = np.where((np.abs(den) > 1e-12) & (t > EPS), t, np.inf)
            hit = t < best
            best[hit], idx[hit] = t[hit], ns + j
        return best, idx

    def surface(self, o, d, t, idx):
        x = o + d * t[:, None]
        ns = len(self.sc)
        n = np.zeros_like(x)
        mat = np.zeros(len(x), int)
        sph = idx < ns
        if sph.any():
            n[sph] = (x[sph] - self.sc[idx[sph]]) / self.sr[idx[sph], None]
            mat[sph] = self.sm[idx[sph]]
        pl = ~sph
        if pl.any():
            n[pl] = self.pn[idx[pl] - ns]
            mat[pl] = self.pm[idx[pl] - ns]
        return x, n, mat


def _cone_pdf(x, c, r):
    """Solid-angle pdf of uniform cone sampling of sphere (c, r) seen from each x."""
    d2 = np.einsum("ij,ij->i", c - x, c - x)
    return 1.0 / (2 * np.pi * _one_minus_cos_max(r * r / d2))


def _one_minus_cos_max(s):
    """1 - sqrt(1 - s) for s = (r/d)^2, without cancellation for far lights."""
    s = np.minimum(s, 1.0)
    return s / (1.0 + np.sqrt(1.0 - s))


def _fresnel_exact(cos_i, eta):
    """Unpolarised dielectric reflectance; eta = n_t / n_i. 1 under total internal reflection."""
    sin2_t = (1.0 - cos_i ** 2) / eta ** 2
    tir = sin2_t >= 1.0
    cos_t = np.sqrt(np.maximum(0.0, 1.0 - sin2_t))
    rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    return np.where(tir, 1.0, 0.5 * (rs * rs + rp * rp)), cos_t, tir


def _power(a, b):
    return a * a / (a * a + b * b)


def render(scene: dict | str, width: int, height: int, spp: int, seed: int,
           bugs: tuple[str, ...] = (), chunk_spp: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """(mean, variance of the mean), both H x W x 3 float64, of one scene with the given bugs."""
    for b in bugs:
        if b not in BUGS:
            raise ValueError(f"unknown bug {b!r}")
    scene = SCENES[scene] if isinstance(scene, str) else scene
    cs = _Compiled(scene)
    rng = np.random.default_rng(seed)
    total = np.zeros((height * width, 3))
    total2 = np.zeros((height * width, 3))
    done = 0
    while done < spp:
        k = min(chunk_spp, spp - done)
        radiance = _trace(cs, scene["camera"], width, height, k, rng, bugs)  # (k, H*W, 3)
        total += radiance.sum(axis=0)
        total2 += (radiance ** 2).sum(axis=0)
        done += k
    mean = total / spp
    var = np.maximum(total2 / spp - mean ** 2, 0.0) * spp / max(spp - 1, 1) / spp
    mean, var = mean.reshape(height, width, 3), var.reshape(height, width, 3)
    if "double_gamma" in bugs:
        mean = srgb_encode(mean)
    return mean, var


def srgb_encode(linear):
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def _trace(cs: _Compiled, camera, width, height, k, rng, bugs):
    pos, look, fov = (np.array(camera[0], float), np.array(camera[1], float), camera[2])
    fwd = _normalize(look - pos)
    right = _normalize(np.cross(fwd, np.array([0.0, 1.0, 0.0])))
    up = np.cross(right, fwd)
    tan = np.tan(np.radians(fov) / 2)
    n = k * width * height
    pix = np.tile(np.arange(width * height), k)
    px = (pix % width + rng.random(n)) / width * 2 - 1
    py = 1 - (pix // width + rng.random(n)) / height * 2
    d = _normalize(fwd + (px * tan * width / height)[:, None] * right + (py * tan)[:, None] * up)
    o = np.tile(pos, (n, 1))
    T = np.ones((n, 3))
    L = np.zeros((n, 3))
    alive = np.ones(n, bool)
    prev_pdf = np.zeros(n)          # BSDF pdf (solid angle) of the last bounce; 0: specular
    prev_x = o.copy()
    n_lights = len(cs.lights)
    nee_lights = cs.lights[:-1] if "lost_light" in bugs else cs.lights
    for depth in range(MAX_DEPTH):
        a = np.flatnonzero(alive)
        if a.size == 0:
            break
        t, idx = cs.intersect(o[a], d[a])
        miss = idx < 0
        alive[a[miss]] = False
        a, t, idx = a[~miss], t[~miss], idx[~miss]
        x, nrm, mat = cs.surface(o[a], d[a], t, idx)
        kind = cs.kind[mat]
        # Emission found by the path: full weight from the camera or a specular bounce,
        # else the MIS weight against light sampling of the same light.
        em = kind == 2
        if em.any():
            e_idx = a[em]
            w = np.ones(e_idx.size)
            diffuse_prev = prev_pdf[e_idx] > 0
            if "no_mis" not in bugs and diffuse_prev.any():
                sph = idx[em][diffuse_prev]
                lp = _cone_pdf(prev_x[e_idx[diffuse_prev]], cs.sc[sph], cs.sr[sph])
                w[diffuse_prev] = _power(prev_pdf[e_idx[diffuse_prev]], lp)
            L[e_idx] += T[e_idx] * cs.emission[mat[em]] * w[:, None]
            alive[e_idx] = False
        # Diffuse surfaces: NEE of each light, then a cosine-weighted bounce.
        df = kind == 0
        if df.any():
            di = a[df]
            xd, nd = x[df], nrm[df]
            flip = np.einsum("ij,ij->i", nd, d[di]) > 0
            nd = np.where(flip[:, None], -nd, nd)
            alb = cs.albedo[mat[df]]
            for li in nee_lights:
                c, r = cs.sc[li], cs.sr[li]
                to_c = c - xd
                dist2 = np.einsum("ij,ij->i", to_c, to_c)
                one_minus = _one_minus_cos_max(r * r / dist2)
                u1, u2 = rng.random(di.size), rng.random(di.size)
                cos_t = 1 - u1 * one_minus
                sin_t = np.sqrt(np.maximum(0.0, 1 - cos_t ** 2))
                phi = 2 * np.pi * u2
                w_axis = to_c / np.sqrt(dist2)[:, None]
                tt, bb = _frame(w_axis)
                wi = (tt * (sin_t * np.cos(phi))[:, None] + bb * (sin_t * np.sin(phi))[:, None]
                      + w_axis * cos_t[:, None])
                pdf_l = 1.0 / (2 * np.pi * one_minus)
                cos_s = np.einsum("ij,ij->i", wi, nd)
                ok = cos_s > 0
                ts, hit = cs.intersect(xd + nd * EPS, wi)
                ok &= hit == li
                pdf_b = np.maximum(cos_s, 0.0) / np.pi
                w = np.ones(di.size) if "no_mis" in bugs else _power(pdf_l, pdf_b)
                geo = np.ones(di.size) if "missing_cosine" in bugs else np.maximum(cos_s, 0.0)
                contrib = (T[di] * alb / np.pi * cs.emission[cs.sm[li]] * (geo * w / pdf_l)[:, None])
                L[di] += np.where(ok[:, None], contrib, 0.0)
            u1, u2 = rng.random(di.size), rng.random(di.size)
            r_ = np.sqrt(u1)
            phi = 2 * np.pi * u2
            tt, bb = _frame(nd)
            z = np.sqrt(np.maximum(0.0, 1 - u1))
            wo = tt * (r_ * np.cos(phi))[:, None] + bb * (r_ * np.sin(phi))[:, None] + nd * z[:, None]
            T[di] *= alb
            prev_pdf[di] = z / np.pi
            prev_x[di] = xd
            o[di] = xd + nd * EPS
            d[di] = wo
        # Glass: reflect with probability F, else refract (colourless, so the weight stays 1).
        gl = kind == 1
        if gl.any():
            gi = a[gl]
            xg, ng, dg = x[gl], nrm[gl], d[gi]
            cos_i = -np.einsum("ij,ij->i", ng, dg)
            entering = cos_i > 0
            eta = np.where(entering, cs.ior[mat[gl]], 1.0 / cs.ior[mat[gl]])
            nf = np.where(entering[:, None], ng, -ng)
            cos_i = np.abs(cos_i)
            F, cos_t, tir = _fresnel_exact(cos_i, eta)
            if "schlick" in bugs:
                r0 = ((eta - 1) / (eta + 1)) ** 2
                F = np.where(tir, 1.0, r0 + (1 - r0) * (1 - cos_i) ** 5)
            refl = rng.random(gi.size) < F
            r_dir = dg + 2 * cos_i[:, None] * nf
            t_dir = dg / eta[:, None] + (cos_i / eta - cos_t)[:, None] * nf
            new = np.where(refl[:, None], r_dir, t_dir)
            off = np.where(refl[:, None], nf, -nf) * EPS
            prev_pdf[gi] = 0.0
            o[gi] = xg + off
            d[gi] = _normalize(new)
        # Russian roulette on the surviving paths.
        if depth + 1 >= RR_START_DEPTH:
            s = np.flatnonzero(alive)
            p = np.minimum(T[s].max(axis=1), RR_MAX_SURVIVAL)
            die = rng.random(s.size) >= p
            alive[s[die]] = False
            keep = s[~die]
            if "biased_rr" not in bugs:
                T[keep] /= p[~die][:, None]
    return L.reshape(k, width * height, 3)
