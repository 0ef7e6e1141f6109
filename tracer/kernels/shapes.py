"""Ray-shape intersection: spheres and planes. Directions are unit vectors.

Each function returns hit distances; choosing the closest and avoiding the surface a ray
starts on is the integrator's job (it knows which object that is).
"""
import math

from .jit import kernel
from .vec import dot, madd, sub

INF = math.inf


@kernel
def sphere_roots(cx, cy, cz, radius, o, d):
    """Both ray parameters where the ray meets the sphere, ascending; (inf, inf) on a miss.
    (No early exit for spheres behind the ray: that branch mispredicts often enough to cost
    ~10% of the whole render, measured with bench/vs_cpp.sh.)

    The discriminant is r^2 - |f - (f.d) d|^2 rather than (f.d)^2 - (|f|^2 - r^2): the same
    number, but without the cancellation that loses small, distant spheres (Ray Tracing Gems,
    ch. 7). The roots come from the numerically stable pair q and c/q.
    """
    f = sub(o, (cx, cy, cz))
    b = dot(f, d)
    r2 = radius * radius
    c = dot(f, f) - r2
    closest = madd(f, d, -b)
    disc = r2 - dot(closest, closest)
    if disc < 0.0:
        return INF, INF
    q = -b - math.copysign(math.sqrt(disc), b)
    if q == 0.0:
        return INF, INF
    t0 = c / q
    if t0 < q:
        return t0, q
    return q, t0


@kernel
def plane_distance(nx, ny, nz, offset, o, d):
    """Ray parameter where the ray meets the plane n.x = offset; inf when parallel or behind."""
    denom = nx * d[0] + ny * d[1] + nz * d[2]
    if denom == 0.0:
        return INF
    t = (offset - (nx * o[0] + ny * o[1] + nz * o[2])) / denom
    if t > 0.0:
        return t
    return INF
