"""Materials: the diffuse, mirror and glass scattering models, as sample functions.

Weights are exact: f cos / pdf. Normals passed here face the side the ray arrives from.
"""
import math

from . import codes
from .jit import kernel
from .trig import cos_sin_turns
from .vec import dot, from_local, madd, orthonormal_basis, scale

INV_PI = 1.0 / math.pi
INV_TWO_PI = 1.0 / (2.0 * math.pi)


@kernel
def sample_diffuse(n, u1, u2, mode):
    """A direction on n's hemisphere; returns (direction, weight / albedo, pdf, cos).

    cosine: pdf cos/pi, so f cos / pdf = albedo. uniform (the lecture's): pdf 1/(2 pi), so
    f cos / pdf = 2 albedo cos.
    """
    u, v = orthonormal_basis(n)
    c, s = cos_sin_turns(u2)
    if mode == codes.DIFFUSE_COSINE:
        r = math.sqrt(u1)
        z = math.sqrt(max(0.0, 1.0 - u1))
        return from_local(u, v, n, r * c, r * s, z), 1.0, z * INV_PI, z
    z = u1
    r = math.sqrt(max(0.0, 1.0 - z * z))
    return from_local(u, v, n, r * c, r * s, z), 2.0 * z, INV_TWO_PI, z


@kernel
def diffuse_pdf(cos_theta, mode):
    if mode == codes.DIFFUSE_COSINE:
        return max(cos_theta, 0.0) * INV_PI
    return INV_TWO_PI


@kernel
def reflect(d, n):
    return madd(d, n, -2.0 * dot(d, n))


@kernel
def fresnel_exact(cos_i, eta):
    """Unpolarised Fresnel reflectance of a smooth dielectric; eta = n_incident / n_transmitted.
    Returns (F, cos_t); F = 1 and cos_t = 0 under total internal reflection."""
    sin2_t = eta * eta * max(0.0, 1.0 - cos_i * cos_i)
    if sin2_t >= 1.0:
        return 1.0, 0.0
    cos_t = math.sqrt(1.0 - sin2_t)
    rs = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    rp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    return 0.5 * (rs * rs + rp * rp), cos_t


@kernel
def fresnel_schlick(cos_i, eta):
    """Schlick's approximation, with the cosine taken on the optically thinner side (the form
    that stays right from inside); the same total internal reflection as the exact form."""
    sin2_t = eta * eta * max(0.0, 1.0 - cos_i * cos_i)
    if sin2_t >= 1.0:
        return 1.0, 0.0
    cos_t = math.sqrt(1.0 - sin2_t)
    r0 = (eta - 1.0) / (eta + 1.0)
    r0 *= r0
    c = cos_i if eta <= 1.0 else cos_t
    m = 1.0 - c
    return r0 + (1.0 - r0) * (m * m) * (m * m) * m, cos_t


@kernel
def refract(d, n, eta, cos_i, cos_t):
    """Snell's law in vector form: eta d + (eta cos_i - cos_t) n, n facing the incoming ray."""
    return madd(scale(d, eta), n, eta * cos_i - cos_t)
