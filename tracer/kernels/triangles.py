"""Watertight ray/triangle intersection (Woop, Benthin and Wald, JCGT 2013; pbrt-v4 6.5.3).

The ray is made the +z axis of a sheared frame (its largest direction component becomes z),
every vertex is moved into that frame, and the three 2D edge functions decide the hit. A shared
edge is evaluated from the same transformed vertices by both of its triangles, once as
a.x b.y - a.y b.x and once as b.x a.y - b.y a.x: with each product and the difference rounded
once these are exact negations, so a ray through the edge has a sign for it that the two
triangles agree on, and it cannot pass between them. Fused multiply-adds would break that
symmetry (one product rounded, the other exact). The kernels fuse only where kernels.vec.fma
says (kernels.jit), never here; edge_function's form keeps its products apart even where a
compiler would contract (it was written when the kernels let LLVM contract everywhere).

Triangles are rows of 9 floats: the three vertices. Each vertex is stored as given (no
precomputed edges), so neighbours see bit-identical shared vertices.
"""
import math

from .jit import kernel
from .vec import cross, fma, normalize

INF = math.inf


@kernel
def edge_function(ax, ay, bx, by):
    """ax by - ay bx with every operation rounded on its own: edge_function(b, a) is exactly
    -edge_function(a, b).

    Both products are compared as well as subtracted: a product with a second use is never
    fused into a multiply-add (LLVM fuses a multiply only into its single use), and the
    comparison changes nothing (equal products subtract to 0). Measured: with plain
    ``ax * by - ay * bx`` (fused) 4 of 2562 rays from the centre of an icosphere through its
    vertices and edge midpoints leaked, also with this helper compiled separately without
    fastmath; with this form, none (tests/tracer/test_triangles.py)."""
    p = ax * by
    q = ay * bx
    if p == q:
        return 0.0
    return p - q


@kernel
def ray_frame(d):
    """(kx, ky, kz, sx, sy, sz) of the ray's sheared frame: kz the axis of d's largest
    magnitude, kx and ky the next two cyclically, s the shear taking d to +z."""
    ax, ay, az = abs(d[0]), abs(d[1]), abs(d[2])
    kz = 0 if ax >= ay and ax >= az else (1 if ay >= az else 2)
    kx = 0 if kz == 2 else kz + 1
    ky = 0 if kx == 2 else kx + 1
    dz = d[kz]
    return kx, ky, kz, -d[kx] / dz, -d[ky] / dz, 1.0 / dz


@kernel
def sheared_edges(tris, k, o, kx, ky, kz, sx, sy):
    """The three edge functions of triangle k in the ray's sheared frame, and its vertices'
    z (unscaled). A vertex's sheared coordinates come out bit-identical in every triangle that
    shares it, whichever slot it sits in: the same operations on the same numbers."""
    z0 = tris[k, kz] - o[kz]
    z1 = tris[k, 3 + kz] - o[kz]
    z2 = tris[k, 6 + kz] - o[kz]
    x0 = fma(sx, z0, tris[k, kx] - o[kx])
    y0 = fma(sy, z0, tris[k, ky] - o[ky])
    x1 = fma(sx, z1, tris[k, 3 + kx] - o[kx])
    y1 = fma(sy, z1, tris[k, 3 + ky] - o[ky])
    x2 = fma(sx, z2, tris[k, 6 + kx] - o[kx])
    y2 = fma(sy, z2, tris[k, 6 + ky] - o[ky])
    return (edge_function(x1, y1, x2, y2), edge_function(x2, y2, x0, y0),
            edge_function(x0, y0, x1, y1), z0, z1, z2)


@kernel
def triangle_distance(tris, k, o, frame):
    """Ray parameter t > 0 where the ray (origin o, frame from ray_frame) meets triangle k;
    inf on a miss. Edge and vertex hits count as hits."""
    kx, ky, kz, sx, sy, sz = frame
    e0, e1, e2, z0, z1, z2 = sheared_edges(tris, k, o, kx, ky, kz, sx, sy)
    if (e0 < 0.0 or e1 < 0.0 or e2 < 0.0) and (e0 > 0.0 or e1 > 0.0 or e2 > 0.0):
        return INF
    det = e0 + e1 + e2
    if det == 0.0:
        return INF
    t = fma(e2, z2, fma(e1, z1, e0 * z0)) * sz / det
    if t > 0.0:
        return t
    return INF


@kernel
def triangle_normal(tris, k):
    """Unit geometric normal of triangle k, by its winding (counter-clockwise: towards you)."""
    e1 = (tris[k, 3] - tris[k, 0], tris[k, 4] - tris[k, 1], tris[k, 5] - tris[k, 2])
    e2 = (tris[k, 6] - tris[k, 0], tris[k, 7] - tris[k, 1], tris[k, 8] - tris[k, 2])
    return normalize(cross(e1, e2))


@kernel
def triangle_point(tris, k, u1, u2):
    """A point uniformly distributed by area on triangle k (the square-root warp)."""
    su = math.sqrt(u1)
    b0 = 1.0 - su
    b1 = u2 * su
    b2 = 1.0 - b0 - b1
    return (b0 * tris[k, 0] + b1 * tris[k, 3] + b2 * tris[k, 6],
            b0 * tris[k, 1] + b1 * tris[k, 4] + b2 * tris[k, 7],
            b0 * tris[k, 2] + b1 * tris[k, 5] + b2 * tris[k, 8])
