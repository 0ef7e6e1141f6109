"""Building the bounding volume hierarchy: binned SAH over primitive boxes, in Numba.

The tree is three flat arrays (the traversal is tracer.kernels.bvh):
  bounds[n_nodes, 6]  min xyz, max xyz of each node
  nodes[n_nodes, 3]   interior: (left child, right child, split axis);
                      leaf: (first index into prims, primitive count, -1)
  prims[n_prims]      primitive ids in leaf order
Binned SAH as in pbrt-v4 (4.3): centroids binned into BVH_BUCKETS buckets along the widest
centroid axis, the cheapest of the bucket boundaries taken if it beats a leaf; leaves hold at
most BVH_MAX_LEAF primitives. Iterative with an explicit stack, O(n log n): one million
triangles build in about a second (docs/performance.md).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from . import constants as C

LEAF = -1
_NB = C.BVH_BUCKETS
_MAX_LEAF = C.BVH_MAX_LEAF
_MAX_DEPTH = C.BVH_STACK
#: Past this depth nodes split by count: log2(MAX_TRIANGLES) < 32 more levels fit the stack.
_SAH_DEPTH = C.BVH_STACK - 40


@njit(cache=True)
def _area(x0, y0, z0, x1, y1, z1):
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    return 2.0 * (dx * dy + dy * dz + dz * dx)


@njit(cache=True)
def _build(lo, hi, prims, bounds, nodes):
    """Fill bounds/nodes (preallocated, 2n - 1 rows); returns the node count and the depth."""
    n = lo.shape[0]
    cent = (lo + hi) * 0.5
    stack = np.empty((_MAX_DEPTH * 2, 3), dtype=np.int64)  # (node, start, end)
    depth_of = np.zeros(_MAX_DEPTH * 2, dtype=np.int64)
    sp = 0
    stack[0, 0], stack[0, 1], stack[0, 2] = 0, 0, n
    sp = 1
    count = 1
    max_depth = 0
    b_count = np.zeros(_NB, dtype=np.int64)
    b_box = np.empty((_NB, 6))
    cost = np.empty(_NB - 1)
    while sp > 0:
        sp -= 1
        node, s, e = stack[sp, 0], stack[sp, 1], stack[sp, 2]
        depth = depth_of[sp]
        if depth > max_depth:
            max_depth = depth
        # Node box and centroid box.
        bx0 = by0 = bz0 = np.inf
        bx1 = by1 = bz1 = -np.inf
        cx0 = cy0 = cz0 = np.inf
        cx1 = cy1 = cz1 = -np.inf
        for i in range(s, e):
            p = prims[i]
            bx0 = min(bx0, lo[p, 0]); by0 = min(by0, lo[p, 1]); bz0 = min(bz0, lo[p, 2])
            bx1 = max(bx1, hi[p, 0]); by1 = max(by1, hi[p, 1]); bz1 = max(bz1, hi[p, 2])
            cx0 = min(cx0, cent[p, 0]); cy0 = min(cy0, cent[p, 1]); cz0 = min(cz0, cent[p, 2])
            cx1 = max(cx1, cent[p, 0]); cy1 = max(cy1, cent[p, 1]); cz1 = max(cz1, cent[p, 2])
        bounds[node, 0], bounds[node, 1], bounds[node, 2] = bx0, by0, bz0
        bounds[node, 3], bounds[node, 4], bounds[node, 5] = bx1, by1, bz1
        m = e - s
        ex, ey, ez = cx1 - cx0, cy1 - cy0, cz1 - cz0
        axis = 0
        extent, cmin = ex, cx0
        if ey > extent:
            axis, extent, cmin = 1, ey, cy0
        if ez > extent:
            axis, extent, cmin = 2, ez, cz0
        mid = -1
        if m <= 1:
            mid = -1
        elif not extent > 0.0 or depth >= _SAH_DEPTH:
            # Every centroid coincides (SAH cannot split), or SAH has made a very deep, skewed
            # tree: halve by count if too many for a leaf. Halving keeps any tree shallower than
            # the traversal stack.
            if m > _MAX_LEAF:
                mid = s + m // 2
        else:
            b_count[:] = 0
            for b in range(_NB):
                b_box[b, 0] = b_box[b, 1] = b_box[b, 2] = np.inf
                b_box[b, 3] = b_box[b, 4] = b_box[b, 5] = -np.inf
            scale = _NB / extent
            for i in range(s, e):
                p = prims[i]
                b = min(int((cent[p, axis] - cmin) * scale), _NB - 1)
                b_count[b] += 1
                for k in range(3):
                    b_box[b, k] = min(b_box[b, k], lo[p, k])
                    b_box[b, 3 + k] = max(b_box[b, 3 + k], hi[p, k])
            # Sweep from below, then from above: cost[j] splits after bucket j.
            n_below = 0
            x0 = y0 = z0 = np.inf
            x1 = y1 = z1 = -np.inf
            for j in range(_NB - 1):
                n_below += b_count[j]
                if b_count[j] > 0:
                    x0 = min(x0, b_box[j, 0]); y0 = min(y0, b_box[j, 1]); z0 = min(z0, b_box[j, 2])
                    x1 = max(x1, b_box[j, 3]); y1 = max(y1, b_box[j, 4]); z1 = max(z1, b_box[j, 5])
                cost[j] = n_below * _area(x0, y0, z0, x1, y1, z1) if n_below > 0 else np.inf
            n_above = 0
            x0 = y0 = z0 = np.inf
            x1 = y1 = z1 = -np.inf
            for j in range(_NB - 1, 0, -1):
                n_above += b_count[j]
                if b_count[j] > 0:
                    x0 = min(x0, b_box[j, 0]); y0 = min(y0, b_box[j, 1]); z0 = min(z0, b_box[j, 2])
                    x1 = max(x1, b_box[j, 3]); y1 = max(y1, b_box[j, 4]); z1 = max(z1, b_box[j, 5])
                if n_above > 0 and cost[j - 1] < np.inf:
                    cost[j - 1] += n_above * _area(x0, y0, z0, x1, y1, z1)
                else:
                    cost[j - 1] = np.inf
            best = 0
            for j in range(1, _NB - 1):
                if cost[j] < cost[best]:
                    best = j
            # pbrt-v4: relative costs of 1 per primitive test and 1/2 per box traversal.
            area = _area(bx0, by0, bz0, bx1, by1, bz1)
            split_cost = 0.5 + cost[best] / area if area > 0.0 else 0.5 + cost[best]
            if m > _MAX_LEAF or split_cost < m:
                # Partition prims[s:e] in place: buckets <= best first.
                i, j = s, e - 1
                while i <= j:
                    p = prims[i]
                    if min(int((cent[p, axis] - cmin) * scale), _NB - 1) <= best:
                        i += 1
                    else:
                        prims[i], prims[j] = prims[j], prims[i]
                        j -= 1
                mid = i
                if mid == s or mid == e:  # cannot happen with a finite cost; stay safe
                    mid = s + m // 2
        if mid < 0:
            nodes[node, 0], nodes[node, 1], nodes[node, 2] = s, m, LEAF
            continue
        if depth + 1 >= _MAX_DEPTH:
            return -1, depth + 1
        left, right = count, count + 1
        count += 2
        nodes[node, 0], nodes[node, 1], nodes[node, 2] = left, right, axis
        stack[sp, 0], stack[sp, 1], stack[sp, 2] = right, mid, e
        depth_of[sp] = depth + 1
        sp += 1
        stack[sp, 0], stack[sp, 1], stack[sp, 2] = left, s, mid
        depth_of[sp] = depth + 1
        sp += 1
    return count, max_depth


def build_bvh(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bounds, nodes, prims) of a BVH over the boxes lo[i]..hi[i] (n, 3); prims are 0..n-1."""
    n = lo.shape[0]
    prims = np.arange(n, dtype=np.int64)
    if n == 0:
        return np.zeros((0, 6)), np.zeros((0, 3), dtype=np.int64), prims
    bounds = np.empty((2 * n - 1, 6))
    nodes = np.empty((2 * n - 1, 3), dtype=np.int64)
    count, depth = _build(np.ascontiguousarray(lo, dtype=np.float64),
                          np.ascontiguousarray(hi, dtype=np.float64), prims, bounds, nodes)
    assert count > 0, f"BVH deeper than {C.BVH_STACK} levels"  # halving below _SAH_DEPTH prevents it
    return bounds[:count].copy(), nodes[:count].copy(), prims
