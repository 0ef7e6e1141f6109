"""Sampling emissive spheres by the solid angle they subtend (the cone of directions to them)."""
import math

from .jit import kernel
from .trig import cos_sin_turns
from .vec import dot, from_local, orthonormal_basis, scale, sub

TWO_PI = 2.0 * math.pi


@kernel
def cone_one_minus_cos(sin2_max):
    """1 - cos(theta_max) = sin^2 / (1 + cos): the same value as 1 - sqrt(1 - sin^2) without
    its cancellation, so small or distant lights (sin^2 -> 0) keep their full precision; it
    tends to the small-angle form sin^2 / 2."""
    return sin2_max / (1.0 + math.sqrt(1.0 - sin2_max))


@kernel
def sphere_cone(p, cx, cy, cz, radius):
    """(axis, dist, 1 - cos theta_max) of the cone from p to the sphere; omc = 0 when p is
    inside or on the sphere (then the sphere cannot be sampled this way)."""
    w = sub((cx, cy, cz), p)
    dist2 = dot(w, w)
    r2 = radius * radius
    if dist2 <= r2:
        return w, 0.0, 0.0
    dist = math.sqrt(dist2)
    return scale(w, 1.0 / dist), dist, cone_one_minus_cos(r2 / dist2)


@kernel
def sample_cone(axis, omc, u1, u2):
    """A direction uniform in the cone around axis with 1 - cos theta_max = omc."""
    one_minus_cos = u1 * omc
    cos_t = 1.0 - one_minus_cos
    sin_t = math.sqrt(max(0.0, one_minus_cos * (2.0 - one_minus_cos)))
    c, s = cos_sin_turns(u2)
    u, v = orthonormal_basis(axis)
    return from_local(u, v, axis, sin_t * c, sin_t * s, cos_t)


@kernel
def cone_pdf(omc):
    """Solid-angle density of uniform cone sampling."""
    return 1.0 / (TWO_PI * omc)


@kernel
def choose_light(cdf, u):
    """The first light k with u < cdf[k] (cdf ascending, last entry 1): light k is chosen with
    probability cdf[k] - cdf[k - 1]. Binary search."""
    lo = 0
    hi = cdf.shape[0] - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if u < cdf[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@kernel
def triangle_light_pdf(probability, area, dist, cos_light):
    """Solid-angle density of choosing the triangle (with probability) and a point uniform by
    area on it, seen at distance dist and |cos| cos_light to its normal: dist^2 / (area cos)."""
    return probability * dist * dist / (area * cos_light)
