"""Textures: a reflectance looked up by the hit's texture coordinates (Mitsuba 3's conventions).

Texture coordinates (hit_uv): a sphere's u = atan2(y, x) / 2 pi in [0, 1), v = theta / pi
(theta from +z) of (p - centre) / radius; a plane's u = (p - point) . t, v = (p - point) . b
(tracer.compile builds t and b); a triangle's uv interpolated from its corners' by the hit's
barycentrics (corners (0, 0), (1, 0), (0, 1) when it has none: uv = (b1, b2)).

Texture table (tracer.compile): params[nt, N_TEX_PARAMS] (columns below) and texels[n, 3]
(float32, linear RGB, every image's rows one after another, row 0 the image's top).
A checkerboard is color0 where frac(u') > 1/2 and frac(v') > 1/2 agree, else color1, with
(u', v') = scale * (u, v): what Mitsuba 3.9.1's checkerboard evaluates (color0 at uv (1/4, 1/4)).
The issue's text says "differ" (older Mitsuba 3 code); the references are Mitsuba 3.9.1's.
An image maps (u', v') = (0, 0) to its top-left corner, (1, 1) to
its bottom-right; bilinear filtering puts texel centres at (i + 1/2) / width (Mitsuba's bitmap).
"""
import math

import numpy as np

from .jit import kernel, shared_kernel

TEX_CHECKERBOARD = 0
TEX_IMAGE = 1
FILTER_BILINEAR = 0
FILTER_NEAREST = 1
WRAP_REPEAT = 0
WRAP_CLAMP = 1
WRAP_MIRROR = 2
# Columns of the parameter table.
T_KIND = 0
T_COLOR0 = 1   # 3 values
T_COLOR1 = 4   # 3 values
T_SCALE_U = 7
T_SCALE_V = 8
T_OFFSET = 9   # first texel of the image in texels
T_WIDTH = 10
T_HEIGHT = 11
T_FILTER = 12
T_WRAP = 13
N_TEX_PARAMS = 14

INV_TWO_PI = 0.5 / math.pi
INV_PI = 1.0 / math.pi


@kernel
def sphere_uv(cx, cy, cz, radius, p):
    x, y, z = (p[0] - cx) / radius, (p[1] - cy) / radius, (p[2] - cz) / radius
    u = math.atan2(y, x) * INV_TWO_PI
    if u < 0.0:
        u += 1.0
    return u, math.acos(min(1.0, max(-1.0, z))) * INV_PI


@kernel
def plane_uv(frames, j, p):
    """frames[j] = point (3), t (3), b (3)."""
    dx, dy, dz = p[0] - frames[j, 0], p[1] - frames[j, 1], p[2] - frames[j, 2]
    return (dx * frames[j, 3] + dy * frames[j, 4] + dz * frames[j, 5],
            dx * frames[j, 6] + dy * frames[j, 7] + dz * frames[j, 8])


@kernel
def triangle_uv(tris, uvs, k, p):
    """uvs[k] = (u0, v0, u1, v1, u2, v2); barycentrics of p (on the triangle's plane)."""
    e1 = (tris[k, 3] - tris[k, 0], tris[k, 4] - tris[k, 1], tris[k, 5] - tris[k, 2])
    e2 = (tris[k, 6] - tris[k, 0], tris[k, 7] - tris[k, 1], tris[k, 8] - tris[k, 2])
    w = (p[0] - tris[k, 0], p[1] - tris[k, 1], p[2] - tris[k, 2])
    d11 = e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]
    d12 = e1[0] * e2[0] + e1[1] * e2[1] + e1[2] * e2[2]
    d22 = e2[0] * e2[0] + e2[1] * e2[1] + e2[2] * e2[2]
    dw1 = w[0] * e1[0] + w[1] * e1[1] + w[2] * e1[2]
    dw2 = w[0] * e2[0] + w[1] * e2[1] + w[2] * e2[2]
    inv = 1.0 / (d11 * d22 - d12 * d12)
    b1 = min(1.0, max(0.0, (d22 * dw1 - d12 * dw2) * inv))
    b2 = min(1.0 - b1, max(0.0, (d11 * dw2 - d12 * dw1) * inv))
    b0 = 1.0 - b1 - b2
    return (b0 * uvs[k, 0] + b1 * uvs[k, 2] + b2 * uvs[k, 4],
            b0 * uvs[k, 1] + b1 * uvs[k, 3] + b2 * uvs[k, 5])


@kernel
def _wrap(i, n, mode):
    """Texel index i (a whole float, any magnitude) wrapped into [0, n) as an int. (np.floor, not
    math.floor: in Numba math.floor returns an int64, which overflows at huge coordinates.)"""
    if mode == WRAP_REPEAT:
        i = i - n * np.floor(i / n)
    elif mode == WRAP_MIRROR:
        i = i - 2.0 * n * np.floor(i / (2.0 * n))
        if i >= n:
            i = 2.0 * n - 1.0 - i
    # Clamp (also what rounding at huge |i| may need); written so that NaN (an infinite
    # coordinate) lands on 0 too: min/max pass NaN through, and int(NaN) indexes anywhere.
    if not i > 0.0:
        return 0
    if not i < n - 1.0:
        return int(n) - 1
    return int(i)


@kernel
def _texel(params, texels, t, x, y):
    w, h = params[t, T_WIDTH], params[t, T_HEIGHT]
    mode = params[t, T_WRAP]
    k = int(params[t, T_OFFSET]) + _wrap(y, h, mode) * int(w) + _wrap(x, w, mode)
    return float(texels[k, 0]), float(texels[k, 1]), float(texels[k, 2])


@shared_kernel
def texture_value(params, texels, t, u, v, checkerboard, image):
    """The texture t's RGB at (u, v); checkerboard / image: may the scene have that kind (the
    kernel's feature flags, typed as literals, so an absent kind's code is still deleted).
    Called, not inlined: compiled once per combination of the two flags (at most three) for
    every textured variant; a lookup is a few hundred instructions beside a call's few."""
    u = u * params[t, T_SCALE_U]
    v = v * params[t, T_SCALE_V]
    if checkerboard and (not image or params[t, T_KIND] == TEX_CHECKERBOARD):
        c = T_COLOR0 if ((u - np.floor(u)) > 0.5) == ((v - np.floor(v)) > 0.5) else T_COLOR1
        return params[t, c], params[t, c + 1], params[t, c + 2]
    w, h = params[t, T_WIDTH], params[t, T_HEIGHT]
    if params[t, T_FILTER] == FILTER_NEAREST:
        return _texel(params, texels, t, np.floor(u * w), np.floor(v * h))
    x, y = u * w - 0.5, v * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    if not fx >= 0.0:  # an infinite coordinate: inf - inf
        fx = 0.0
    if not fy >= 0.0:
        fy = 0.0
    a = _texel(params, texels, t, x0, y0)
    b = _texel(params, texels, t, x0 + 1.0, y0)
    c = _texel(params, texels, t, x0, y0 + 1.0)
    d = _texel(params, texels, t, x0 + 1.0, y0 + 1.0)
    return ((1 - fy) * ((1 - fx) * a[0] + fx * b[0]) + fy * ((1 - fx) * c[0] + fx * d[0]),
            (1 - fy) * ((1 - fx) * a[1] + fx * b[1]) + fy * ((1 - fx) * c[1] + fx * d[1]),
            (1 - fy) * ((1 - fx) * a[2] + fx * b[2]) + fy * ((1 - fx) * c[2] + fx * d[2]))
