"""The isotropic GGX (Trowbridge-Reitz) microfacet distribution, as Mitsuba 3's
``MicrofacetDistribution`` with ``sample_visible`` (its ``roughconductor`` / ``roughdielectric``).

alpha is the GGX width (Mitsuba's ``alpha``; the scene's ``roughness``). Shadowing-masking is
the separable Smith form G = G1(wo, m) G1(wi, m), as Mitsuba evaluates it. Normals are sampled
from the distribution of normals visible from wo (Heitz 2018, "Sampling the GGX Distribution of
Visible Normals"): pdf(m) = G1(wo, m) max(0, wo.m) D(m) / wo.z, which cancels most of the
weight's variance (a reflection's weight is G1(wi, m) alone).
"""
import math

from ..jit import kernel
from ..trig import cos_sin_turns

INV_PI = 1.0 / math.pi


@kernel
def ggx_d(alpha, mx, my, mz):
    """D(m): the density of microfacet normals m (per projected area), 0 below the horizon."""
    if mz <= 0.0:
        return 0.0
    a2 = alpha * alpha
    s = (mx * mx + my * my) / a2 + mz * mz
    return INV_PI / (a2 * s * s)


@kernel
def smith_g1(alpha, v, mx, my, mz):
    """Smith's masking of the facet m seen from v: 0 where v sees m's back (a facet normal on
    the other side of the macro-surface than v, or v behind m)."""
    vm = v[0] * mx + v[1] * my + v[2] * mz
    if vm * v[2] <= 0.0:
        return 0.0
    xy2 = v[0] * v[0] + v[1] * v[1]
    if xy2 <= 0.0:
        return 1.0  # normal incidence: tan theta = 0
    # alpha^2 tan^2(theta_v), with tan^2 = (x^2 + y^2) / z^2
    t2 = alpha * alpha * xy2 / (v[2] * v[2])
    return 2.0 / (1.0 + math.sqrt(1.0 + t2))


@kernel
def sample_visible_normal(alpha, wo, u1, u2):
    """A microfacet normal m ~ G1(wo, m) max(0, wo.m) D(m) / wo.z, for wo.z > 0 (Heitz 2018:
    stretch wo to the unit-roughness configuration, sample the projected hemisphere there,
    unstretch the normal)."""
    # Stretch: the GGX of width alpha is the unit hemisphere scaled by alpha in x and y.
    vx, vy, vz = alpha * wo[0], alpha * wo[1], wo[2]
    inv = 1.0 / math.sqrt(vx * vx + vy * vy + vz * vz)
    vx, vy, vz = vx * inv, vy * inv, vz * inv
    # A frame about the stretched view direction (t1 horizontal).
    lensq = vx * vx + vy * vy
    if lensq > 0.0:
        il = 1.0 / math.sqrt(lensq)
        t1x, t1y, t1z = -vy * il, vx * il, 0.0
    else:
        t1x, t1y, t1z = 1.0, 0.0, 0.0
    t2x, t2y, t2z = vy * t1z - vz * t1y, vz * t1x - vx * t1z, vx * t1y - vy * t1x
    # A point on the disk, its upper half squeezed toward the part of the hemisphere wo sees.
    r = math.sqrt(u1)
    c, s = cos_sin_turns(u2)
    p1 = r * c
    p2 = r * s
    s = 0.5 * (1.0 + vz)
    p2 = (1.0 - s) * math.sqrt(max(0.0, 1.0 - p1 * p1)) + s * p2
    p3 = math.sqrt(max(0.0, 1.0 - p1 * p1 - p2 * p2))
    nx = p1 * t1x + p2 * t2x + p3 * vx
    ny = p1 * t1y + p2 * t2y + p3 * vy
    nz = p1 * t1z + p2 * t2z + p3 * vz
    # Unstretch.
    mx, my, mz = alpha * nx, alpha * ny, max(1e-300, nz)
    inv = 1.0 / math.sqrt(mx * mx + my * my + mz * mz)
    return mx * inv, my * inv, mz * inv


@kernel
def visible_normal_pdf(alpha, wo, mx, my, mz):
    """The density (per solid angle of m) with which sample_visible_normal picks m."""
    if wo[2] <= 0.0:
        return 0.0
    wom = wo[0] * mx + wo[1] * my + wo[2] * mz
    if wom <= 0.0:
        return 0.0
    return smith_g1(alpha, wo, mx, my, mz) * wom * ggx_d(alpha, mx, my, mz) / wo[2]
