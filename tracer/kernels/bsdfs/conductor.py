"""Conductors: the exact Fresnel reflectance of a metal (complex IOR eta + i k per channel),
smooth (a mirror) or rough (GGX microfacets), as Mitsuba 3's ``conductor`` / ``roughconductor``.

The reflectance is multiplied by ``specular_reflectance`` (a colour or texture, default 1), as
Mitsuba does; it is not physical but lets a student tint a metal.

Rough: f(wo, wi) = F(wo.m) D(m) G1(wo, m) G1(wi, m) / (4 wo.z wi.z), m = normalize(wo + wi);
sampled through visible normals, so the weight f |wi.z| / pdf is F(wo.m) G1(wi, m).
Single scattering only (as Mitsuba): light that would bounce between facets is lost, which is
why a white rough conductor in a furnace reflects less than 1 (tests/tracer/test_bsdfs.py).
"""
import math

from ..jit import kernel
from .microfacet import ggx_d, sample_visible_normal, smith_g1


@kernel
def fresnel_conductor(cos_i, eta, k):
    """Unpolarised reflectance of a conductor of complex IOR eta + i k (relative to the outside)
    at incidence cosine cos_i in [0, 1]; exact (the Fresnel equations for a complex index, in the
    form without complex arithmetic, pbrt-v3 / Mitsuba 3 fresnel_conductor)."""
    c2 = cos_i * cos_i
    s2 = 1.0 - c2
    s4 = s2 * s2
    t1 = eta * eta - k * k - s2
    a2b2 = math.sqrt(max(0.0, t1 * t1 + 4.0 * eta * eta * k * k))  # a^2 + b^2
    a = math.sqrt(max(0.0, 0.5 * (a2b2 + t1)))
    u = a2b2 + c2
    v = 2.0 * cos_i * a
    rs = (u - v) / (u + v)
    w = a2b2 * c2 + s4
    x = v * s2
    rp = rs * (w - x) / (w + x)
    return 0.5 * (rs + rp)


@kernel
def fresnel_rgb(cos_i, eta, k):
    return (fresnel_conductor(cos_i, eta[0], k[0]), fresnel_conductor(cos_i, eta[1], k[1]),
            fresnel_conductor(cos_i, eta[2], k[2]))


@kernel
def conductor_eval(alpha, eta, k, wo, wi):
    """(f |wi.z| per channel, pdf of conductor_sample) for local wo, wi; alpha > 0."""
    if wo[2] <= 0.0 or wi[2] <= 0.0:
        return (0.0, 0.0, 0.0), 0.0
    hx, hy, hz = wo[0] + wi[0], wo[1] + wi[1], wo[2] + wi[2]
    inv = 1.0 / math.sqrt(hx * hx + hy * hy + hz * hz)
    hx, hy, hz = hx * inv, hy * inv, hz * inv
    d = ggx_d(alpha, hx, hy, hz)
    g1o = smith_g1(alpha, wo, hx, hy, hz)
    common = d * g1o / (4.0 * wo[2])  # the pdf: visible-normal density x reflection Jacobian
    g = common * smith_g1(alpha, wi, hx, hy, hz)
    f = fresnel_rgb(wo[0] * hx + wo[1] * hy + wo[2] * hz, eta, k)
    return (f[0] * g, f[1] * g, f[2] * g), common


@kernel
def conductor_sample(alpha, eta, k, wo, u1, u2):
    """(wi, weight = f |wi.z| / pdf per channel, pdf) for local wo (wo.z > 0); alpha > 0.
    A facet that reflects below the horizon gives weight 0 (the path ends)."""
    mx, my, mz = sample_visible_normal(alpha, wo, u1, u2)
    wom = wo[0] * mx + wo[1] * my + wo[2] * mz
    wi = (2.0 * wom * mx - wo[0], 2.0 * wom * my - wo[1], 2.0 * wom * mz - wo[2])
    if wi[2] <= 0.0 or wom <= 0.0:
        return wi, (0.0, 0.0, 0.0), 0.0
    pdf = ggx_d(alpha, mx, my, mz) * smith_g1(alpha, wo, mx, my, mz) / (4.0 * wo[2])
    g1i = smith_g1(alpha, wi, mx, my, mz)
    f = fresnel_rgb(wom, eta, k)
    return wi, (f[0] * g1i, f[1] * g1i, f[2] * g1i), pdf
