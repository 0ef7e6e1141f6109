"""cos and sin of an angle given in turns (1 turn = 2 pi), for the samplers' azimuths.

Every direction a sampler draws (the diffuse lobe, a sphere light's cone, the microfacet's
visible normals, the lens disk, an environment cell) turns a uniform number u into an azimuth
2 pi u and takes its cosine and sine. libm's sincos reduces any double against pi, to the last
bit, and on the 1M-triangle grid it was 10% of a rendering worker's time (perf, 2026-12-22).
An angle in turns reduces exactly instead: 4u minus its nearest integer q is exact in binary,
and leaves the angle x = (4u - q) pi/2 in [-pi/4, pi/4] plus q quarter turns. On that interval
the Taylor series below, evaluated by Horner's rule with fused multiply-adds, are within about
one unit in the last place of the true values (tests/tracer/test_trig.py measures it against
long double); the quarter turns come out exact (cos of a quarter turn is 0, not 6e-17).
"""
import math

from .jit import kernel
from .vec import fma

HALF_PI = 0.5 * math.pi
#: Taylor coefficients (-1)^k / (2k+1)! of sin x / x and (-1)^k / (2k)! of cos x, k >= 1, up to
#: x^16 and x^18: on |x| <= pi/4 the first term left out is below 1e-19.
S1, S2, S3, S4, S5, S6, S7, S8 = (
    (-1) ** k / math.factorial(2 * k + 1) for k in range(1, 9))
C1, C2, C3, C4, C5, C6, C7, C8, C9 = (
    (-1) ** k / math.factorial(2 * k) for k in range(1, 10))


@kernel
def cos_sin_turns(t):
    """(cos 2 pi t, sin 2 pi t)."""
    t4 = 4.0 * t
    q = math.floor(t4 + 0.5)
    x = (t4 - q) * HALF_PI  # t4 - q is exact: |x| <= pi/4
    x2 = x * x
    s = fma(x2, fma(x2, fma(x2, fma(x2, fma(x2, fma(x2, fma(x2, S8, S7), S6), S5), S4), S3),
                    S2), S1)
    s = fma(x * x2, s, x)
    c = fma(x2, fma(x2, fma(x2, fma(x2, fma(x2, fma(x2, fma(x2, fma(x2, C9, C8), C7), C6), C5),
                                        C4), C3), C2), C1)
    c = fma(x2, c, 1.0)
    # The quarter turns without branches (the quadrant is random, a branch on it mispredicts):
    # q = 1 maps (c, s) to (-s, c), q = 2 to (-c, -s), q = 3 to (s, -c); a sign is a multiply
    # by +-1, exact.
    quadrant = int(q) & 3
    odd = quadrant & 1
    cos_sign = 1.0 - 2.0 * (((quadrant + 1) >> 1) & 1)
    sin_sign = 1.0 - 2.0 * ((quadrant >> 1) & 1)
    return cos_sign * (s if odd else c), sin_sign * (c if odd else s)
