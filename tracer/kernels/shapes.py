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
    denom = dot((nx, ny, nz), d)
    if denom == 0.0:
        return INF
    t = (offset - dot((nx, ny, nz), o)) / denom
    if t > 0.0:
        return t
    return INF


@kernel
def sphere_distance(spheres, i, o, d, leaving, inward):
    """Ray parameter of the hit on sphere i (<= 0 or inf: no hit). ``leaving`` is the surface
    the ray starts on: a sphere is convex, so a ray cannot meet the sphere it leaves again,
    except one it enters, and then only at the far root."""
    t0, t1 = sphere_roots(spheres[i, 0], spheres[i, 1], spheres[i, 2], spheres[i, 3], o, d)
    if i == leaving:
        if not inward:
            return -1.0
        return t1
    return t0 if t0 > 0.0 else t1
