"""A rough dielectric interface (Walter et al. 2007, "Microfacet Models for Refraction through
Rough Surfaces"; Mitsuba 3's ``roughdielectric`` with GGX and visible-normal sampling).

Local frame: wo.z > 0 on the side the ray arrives from; eta = n(other side) / n(this side).
Both lobes are sampled (reflection with probability F(wo.m), the exact dielectric Fresnel term
of the sampled facet, else refraction through it) and evaluated (f |wi.z| for wi on either
side), so next-event estimation and MIS work as on a diffuse surface. Total internal reflection
is F = 1: refraction is then never chosen and evaluates to 0.

Radiance is carried (Mitsuba's TransportMode::Radiance): refraction scales it by
(n_this / n_other)^2 = 1 / eta^2, as the smooth glass does (kernels/bsdf.py), so the BTDF is not
symmetric; f(wo, wi) / n(wo side)^2 = f(wi, wo) / n(wi side)^2 is (tests/tracer/test_bsdfs.py).
"""
import math

from ..bsdf import fresnel_exact
from ..jit import kernel
from .microfacet import ggx_d, sample_visible_normal, smith_g1


@kernel
def dielectric_eval(alpha, eta, wo, wi):
    """(f |wi.z|, pdf of dielectric_sample) for local wo, wi (a grey BSDF: one number)."""
    if wo[2] <= 0.0 or wi[2] == 0.0:
        return 0.0, 0.0
    reflect = wi[2] > 0.0
    s = 1.0 if reflect else eta
    hx, hy, hz = wo[0] + s * wi[0], wo[1] + s * wi[1], wo[2] + s * wi[2]
    hl = math.sqrt(hx * hx + hy * hy + hz * hz)
    if not hl > 0.0:
        return 0.0, 0.0
    if hz < 0.0:
        hl = -hl  # the facet normal on wo's side of the surface
    hx, hy, hz = hx / hl, hy / hl, hz / hl
    woh = wo[0] * hx + wo[1] * hy + wo[2] * hz
    wih = wi[0] * hx + wi[1] * hy + wi[2] * hz
    d = ggx_d(alpha, hx, hy, hz)
    g1o = smith_g1(alpha, wo, hx, hy, hz)
    g1i = smith_g1(alpha, wi, hx, hy, hz)
    if woh <= 0.0 or d * g1o * g1i <= 0.0:
        return 0.0, 0.0
    fr, _ = fresnel_exact(woh, 1.0 / eta)
    if reflect:
        common = d * g1o / (4.0 * wo[2])
        return fr * common * g1i, fr * common
    denom = woh + eta * wih
    common = (1.0 - fr) * d * g1o * woh * abs(wih) / (wo[2] * denom * denom)
    return common * g1i, common * eta * eta


@kernel
def dielectric_sample(alpha, eta, wo, u1, u2, u_choice):
    """(wi, weight = f |wi.z| / pdf, pdf, refracted) for local wo (wo.z > 0). A sampled
    direction on the wrong side of the surface gives weight 0 (the path ends)."""
    mx, my, mz = sample_visible_normal(alpha, wo, u1, u2)
    woh = wo[0] * mx + wo[1] * my + wo[2] * mz
    if woh <= 0.0:
        return wo, 0.0, 0.0, False
    fr, cos_t = fresnel_exact(woh, 1.0 / eta)
    pdf_m = ggx_d(alpha, mx, my, mz) * smith_g1(alpha, wo, mx, my, mz) * woh / wo[2]
    if u_choice < fr:
        wi = (2.0 * woh * mx - wo[0], 2.0 * woh * my - wo[1], 2.0 * woh * mz - wo[2])
        if wi[2] <= 0.0:
            return wi, 0.0, 0.0, False
        return wi, smith_g1(alpha, wi, mx, my, mz), fr * pdf_m / (4.0 * woh), False
    # Snell through the facet: wi = e (-wo) + (e cos_i - cos_t) m with e = 1 / eta.
    e = 1.0 / eta
    c = e * woh - cos_t
    wi = (c * mx - e * wo[0], c * my - e * wo[1], c * mz - e * wo[2])
    inv = 1.0 / math.sqrt(wi[0] * wi[0] + wi[1] * wi[1] + wi[2] * wi[2])
    wi = (wi[0] * inv, wi[1] * inv, wi[2] * inv)
    if wi[2] >= 0.0:
        return wi, 0.0, 0.0, True
    wih = wi[0] * mx + wi[1] * my + wi[2] * mz
    denom = woh + eta * wih
    pdf = (1.0 - fr) * pdf_m * eta * eta * abs(wih) / (denom * denom)
    return wi, smith_g1(alpha, wi, mx, my, mz) * e * e, pdf, True
