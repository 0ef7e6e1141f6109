"""Closest hit through the BVH (tracer.bvh builds it): explicit stack, near child first.

Primitive ids: sphere i is i, triangle k is ns + k (the integrator's object ids). Ties in t go
to the lower id, as in the linear loop, so BVH and loop return the identical closest hit.
"""
import math

import numpy as np

from .. import constants as C
from .codes import STACK_SLOT
from .embree import SCRATCH_WORDS
from .jit import kernel
from .shapes import sphere_distance
from .triangles import triangle_distance

INF = math.inf
LEAF = -1


@kernel
def box_hit(bounds, node, o, inv, t_max):
    """Does the ray meet the node's box before t_max? Conservative: the far distances are
    enlarged and the near ones shrunk by the bound on their rounding error, and a NaN (a ray in
    a slab's plane with a zero direction component) leaves the interval unchanged."""
    t0 = 0.0
    t1 = t_max
    for a in range(3):
        tn = (bounds[node, a] - o[a]) * inv[a]
        tf = (bounds[node, 3 + a] - o[a]) * inv[a]
        if tn > tf:
            tn, tf = tf, tn
        tf = tf * C.BVH_SLAB_GROWTH
        tn = tn * C.BVH_SLAB_SHRINK  # only a positive tn is kept below, and this lowers it
        t0 = tn if tn > t0 else t0
        t1 = tf if tf < t1 else t1
    return t0 <= t1




@kernel
def with_stack(geometry):
    """geometry with a traversal stack appended: allocated once per kernel call, not per ray
    (with an allocation per ray the 1k-triangle scene of bench/scaling.py traced ~1.3x fewer
    rays/s). Its tail holds Embree's RTCRayHit (kernels.embree)."""
    return geometry[:STACK_SLOT] + (np.empty(C.BVH_STACK + SCRATCH_WORDS, dtype=np.int64),) + \
        geometry[STACK_SLOT:]


@kernel
def bvh_closest(geometry, o, d, leaving, inward, frame):
    """(t, id) of the closest sphere or triangle hit, id -1 on a miss. geometry[STACK_SLOT] is the
    traversal stack (with_stack)."""
    spheres, tris = geometry[0], geometry[6]
    bounds, nodes, prims, stack = geometry[12], geometry[13], geometry[14], geometry[STACK_SLOT]
    ns = spheres.shape[0]
    t_best = INF
    hit = -1
    if nodes.shape[0] == 0:
        return t_best, hit
    inv = (1.0 / d[0], 1.0 / d[1], 1.0 / d[2])
    sp = 0
    node = 0
    while True:
        if box_hit(bounds, node, o, inv, t_best):
            axis = nodes[node, 2]
            if axis == LEAF:
                first = nodes[node, 0]
                for q in range(first, first + nodes[node, 1]):
                    pid = prims[q]
                    if pid < ns:
                        t = sphere_distance(spheres, pid, o, d, leaving, inward)
                    elif pid == leaving:
                        continue
                    else:
                        t = triangle_distance(tris, pid - ns, o, frame)
                    if t > 0.0 and (t < t_best or (t == t_best and pid < hit)):
                        t_best = t
                        hit = pid
            else:
                # Visit the child on the near side of the split first: its hits shorten t_best
                # and let the far child's box be culled.
                if d[axis] < 0.0:
                    stack[sp] = nodes[node, 0]
                    node = nodes[node, 1]
                else:
                    stack[sp] = nodes[node, 1]
                    node = nodes[node, 0]
                sp += 1
                continue
        if sp == 0:
            break
        sp -= 1
        node = stack[sp]
    return t_best, hit
