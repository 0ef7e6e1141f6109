"""Triangles through Embree 4 from inside the kernel: rtcIntersect1 / rtcOccluded1 per ray.

tracer.embree builds the scene and hands the kernel geometry[16] = (RTCScene, address of
rtcIntersect1, address of rtcOccluded1) as int64 values. The call goes through an intrinsic that
takes the function's address as a runtime argument, so nothing process-specific is baked into
the compiled code and cache=True reloads it in a process that maps the library elsewhere (a
ctypes function used as a global is refused by the cache as a "dynamic global"; an address held
in a module-level int is frozen as a constant and crashes the next process).

The RTCRayHit (96 bytes, 16-aligned: ray 48, hit 48) lives in the tail of the traversal stack
(with_stack), so it is allocated once per kernel call, per thread. geomID / instID are set to
RTC_INVALID_GEOMETRY_ID and the mask to all ones before every call, as Embree requires.

Precision: the ray is moved into the scene's rebased frame in float64 (geometry[15], see
tracer.embree.frame) and clipped to the triangles' box before it is rounded to float32, so its
origin is within the mesh's extent and float32 errors are relative to the mesh, not to where it
sits in the world. Embree decides which triangle; the distance is computed again in float64 on
that triangle with the watertight test (tracer.kernels.triangles), or, where float32 and float64
disagree about an edge the ray grazes, as the distance to the triangle's plane (the neighbour
across the edge lies in the same plane to rounding). Self-intersection: the ray's tnear is
EMBREE_TNEAR_REL of the mesh's extent (a relative offset, so it holds at any scale) and a hit on
the surface the ray leaves, or behind its origin in float64, is searched past.
"""
import math

import numpy as np
from llvmlite import ir
from numba import carray, types
from numba.extending import intrinsic

from .. import constants as C
from ..embree import (FRAME_EXTENT, FRAME_HI, FRAME_LO, FRAME_ORIGIN, FRAME_SIZE, HANDLE_INTERSECT,
                      HANDLE_OCCLUDED, HANDLE_SCENE)
from .codes import STACK_SLOT
from .jit import kernel, shared_kernel
from .triangles import ray_frame, triangle_distance
from .vec import cross, dot, sub

INF = math.inf
#: RTC_INVALID_GEOMETRY_ID and an all-ones ray mask.
INVALID_ID = 0xFFFFFFFF
#: Byte offsets in RTCRayHit (rtcore_ray.h).
ORG, TNEAR, DIR, TIME, TFAR, MASK, RAY_ID, FLAGS = 0, 12, 16, 28, 32, 36, 40, 44
PRIM_ID, GEOM_ID, INST_ID, INST_PRIM_ID = 68, 72, 76, 80
#: int64 words appended to the traversal stack for the RTCRayHit (96 bytes + 16 for alignment).
SCRATCH_WORDS = 14


def _void_call(n_args):
    """An intrinsic calling the void C function at a runtime address with n_args pointers and a
    trailing NULL (Embree's optional RTCIntersectArguments / RTCOccludedArguments)."""
    @intrinsic
    def call(typingctx, fn, a, b):
        sig = types.void(fn, a, b)

        def codegen(context, builder, signature, args):
            i8p = ir.IntType(8).as_pointer()
            fnty = ir.FunctionType(ir.VoidType(), [i8p] * (n_args + 1))
            f = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(f, [builder.inttoptr(args[1], i8p), builder.inttoptr(args[2], i8p),
                             ir.Constant(i8p, None)])
            return context.get_dummy_value()
        return sig, codegen
    return call


call_embree = _void_call(2)


def _store(llty, nbty):
    @intrinsic
    def store(typingctx, addr, value):
        def codegen(context, builder, signature, args):
            v = context.cast(builder, args[1], signature.args[1], nbty)
            builder.store(v, builder.inttoptr(args[0], llty.as_pointer()))
            return context.get_dummy_value()
        return types.void(addr, value), codegen
    return store


def _load(llty, nbty):
    @intrinsic
    def load(typingctx, addr):
        def codegen(context, builder, signature, args):
            return builder.load(builder.inttoptr(args[0], llty.as_pointer()))
        return nbty(addr), codegen
    return load


store_f32 = _store(ir.FloatType(), types.float32)
store_u32 = _store(ir.IntType(32), types.uint32)
load_f32 = _load(ir.FloatType(), types.float32)
load_u32 = _load(ir.IntType(32), types.uint32)
load_i64 = _load(ir.IntType(64), types.int64)


@intrinsic
def prefetch(typingctx, addr):
    """Start loading the cache line at addr (llvm.prefetch: a read, kept in every cache level),
    without waiting for it; a hint, so an address outside memory does not fault."""
    sig = types.void(addr)

    def codegen(context, builder, signature, args):
        i8p, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        fn = builder.module.declare_intrinsic(
            "llvm.prefetch", [i8p], ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]))
        builder.call(fn, [builder.inttoptr(args[0], i8p), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()
    return sig, codegen


@kernel
def handle(handles_at, slot):
    """Entry slot (HANDLE_*) of geometry[16], the per-process Embree handles, at handles_at."""
    return load_i64(handles_at + 8 * slot)


@intrinsic
def f64_pointer(typingctx, addr):
    """addr as a float64 pointer, for numba.carray: an array view that holds no reference."""
    sig = types.CPointer(types.float64)(addr)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
    return sig, codegen


@kernel
def rayhit_address(stack):
    """The 16-aligned RTCRayHit in the stack's tail (with_stack)."""
    base = stack.ctypes.data + 8 * C.BVH_STACK
    return (base + 15) & ~15


@kernel
def clip(fr, o, d, t_max):
    """(ray origin in the rebased frame, where the ray enters the triangles' box, where it leaves
    it or t_max if sooner); entry > exit when it misses the box."""
    r = (o[0] - fr[FRAME_ORIGIN], o[1] - fr[FRAME_ORIGIN + 1], o[2] - fr[FRAME_ORIGIN + 2])
    t0 = 0.0
    t1 = t_max
    for a in range(3):
        inv = 1.0 / d[a]
        tn = (fr[FRAME_LO + a] - r[a]) * inv
        tf = (fr[FRAME_HI + a] - r[a]) * inv
        if tn > tf:
            tn, tf = tf, tn
        t0 = tn if tn > t0 else t0  # NaN (a zero component in the slab's plane) keeps t0
        t1 = tf if tf < t1 else t1
    return r, t0, t1


@kernel
def write_ray(ray, r, d, start, tnear, tfar):
    """Fill the RTCRayHit at address ray: origin r + start d (float64, then rounded)."""
    store_f32(ray + ORG, r[0] + d[0] * start)
    store_f32(ray + ORG + 4, r[1] + d[1] * start)
    store_f32(ray + ORG + 8, r[2] + d[2] * start)
    store_f32(ray + TNEAR, tnear)
    store_f32(ray + DIR, d[0])
    store_f32(ray + DIR + 4, d[1])
    store_f32(ray + DIR + 8, d[2])
    store_f32(ray + TIME, 0.0)
    store_f32(ray + TFAR, tfar)
    store_u32(ray + MASK, INVALID_ID)
    store_u32(ray + RAY_ID, 0)
    store_u32(ray + FLAGS, 0)
    store_u32(ray + GEOM_ID, INVALID_ID)
    store_u32(ray + INST_ID, INVALID_ID)
    store_u32(ray + INST_PRIM_ID, INVALID_ID)


@kernel
def plane_t(tris, k, o, d):
    """Distance along the ray to triangle k's plane (inf when parallel)."""
    v0 = (tris[k, 0], tris[k, 1], tris[k, 2])
    n = cross((tris[k, 3] - v0[0], tris[k, 4] - v0[1], tris[k, 5] - v0[2]),
              (tris[k, 6] - v0[0], tris[k, 7] - v0[1], tris[k, 8] - v0[2]))
    den = dot(d, n)
    if den == 0.0:
        return INF
    return dot(sub(v0, o), n) / den


@kernel
def leaving_tnear(ns, nt, leaving, t0, extent):
    """Where Embree starts the ray: past its rounding of the triangle the ray leaves (a relative
    offset, so it holds at any scale); at once from anything else, or from the box's entry."""
    if t0 == 0.0 and ns <= leaving and leaving < ns + nt:
        return C.EMBREE_TNEAR_REL * extent
    return 0.0


@kernel
def embree_first(geometry, o, d, leaving, t_max):
    """The first half of the closest triangle hit before t_max (integrator.closest_hit_begin):
    Embree's first answer, (its primitive or -1, its float32 distance), with that primitive's
    row of triangles already on its way into the cache.
    embree_resolve checks it in float64 and reads that row: work the caller does in between
    (the kernel traces the last vertex's shadow ray there) hides the row's memory latency, which
    on a 1M-triangle mesh was a tenth of the kernel's time (perf)."""
    tris = geometry[6]
    return embree_first_in(tris.ctypes.data, tris.shape[0], tris.shape[1],
                           geometry[15].ctypes.data, geometry[16].ctypes.data,
                           rayhit_address(geometry[STACK_SLOT]), geometry[0].shape[0],
                           o, d, leaving, t_max)


@kernel
def embree_resolve(geometry, o, d, leaving, t_max, prim, t32):
    """The second half (integrator.closest_hit_end): (t, object id) of the closest triangle hit
    from embree_first's answer, (inf, -1) if none; t is float64, on the original coordinates."""
    if prim < 0:
        return INF, -1
    tris = geometry[6]
    return embree_resolve_in(tris.ctypes.data, tris.shape[0], tris.shape[1],
                             geometry[15].ctypes.data, geometry[16].ctypes.data,
                             rayhit_address(geometry[STACK_SLOT]), geometry[0].shape[0],
                             o, d, leaving, t_max, prim, t32)


@kernel
def query_span(fr, ns, nt, o, d, leaving, t_max):
    """(origin in the rebased frame, where the ray enters the triangles' box, tnear, tfar, the
    extent) of a ray's Embree query; the box's entry is past its exit when the ray misses it."""
    r, t0, t1 = clip(fr, o, d, t_max)
    extent = fr[FRAME_EXTENT]
    tnear = leaving_tnear(ns, nt, leaving, t0, extent)
    return r, t0, t1, tnear, (t1 - t0) + C.EMBREE_TNEAR_REL * extent, extent


@shared_kernel
def embree_first_in(tris_at, nt, row, fr_at, handles_at, ray, ns, o, d, leaving, t_max):
    """embree_first on the memory it reads. Called, not inlined: it is the same code in every
    kernel variant with triangles, so it compiles once (and is cached) instead of once per
    variant and call site. It takes addresses and sizes, not arrays: an array argument costs
    an atomic reference count increment and decrement on each side of every call, which on a
    1k-triangle mesh scene was 43% of the kernel's time (perf); the views made here from the
    addresses hold no reference. The caller's arrays outlive the call (the scene holds them)
    and are C-contiguous (compile_scene makes them so, and the kernels' signatures say 'C')."""
    fr = carray(f64_pointer(fr_at), FRAME_SIZE)
    r, t0, t1, tnear, tfar, _ = query_span(fr, ns, nt, o, d, leaving, t_max)
    if not t0 <= t1:
        return -1, 0.0
    write_ray(ray, r, d, t0, tnear, tfar)
    call_embree(handle(handles_at, HANDLE_INTERSECT), handle(handles_at, HANDLE_SCENE), ray)
    if load_u32(ray + GEOM_ID) == INVALID_ID:
        return -1, 0.0
    prim = np.int64(load_u32(ray + PRIM_ID))
    # The row's first, middle and last byte: every cache line it spans (a row is 9 float64).
    at = tris_at + 8 * row * prim
    prefetch(at)
    prefetch(at + 4 * row)
    prefetch(at + 8 * row - 1)
    return prim, np.float64(load_f32(ray + TFAR))


@shared_kernel
def embree_resolve_in(tris_at, nt, row, fr_at, handles_at, ray, ns, o, d, leaving, t_max, prim,
                      t32):
    """embree_resolve on the memory it reads; called, as embree_first_in. The distance on the
    primitive Embree found, again in float64 (float64_hit); past the surface the ray leaves, or
    a hit float64 puts behind the origin, Embree is asked again, EMBREE_MAX_RETRIES times at
    most."""
    tris = carray(f64_pointer(tris_at), (nt, row))
    fr = carray(f64_pointer(fr_at), FRAME_SIZE)
    frame = ray_frame(d)
    t = float64_hit(tris, prim, o, d, frame, ns, leaving)
    if t < INF:
        return t, ns + prim
    # The surface the ray leaves, or a hit float64 puts behind the origin: look beyond it, on
    # the same span (computed again only for such a ray).
    r, t0, _, _, tfar, extent = query_span(fr, ns, nt, o, d, leaving, t_max)
    scene, intersect = handle(handles_at, HANDLE_SCENE), handle(handles_at, HANDLE_INTERSECT)
    for _ in range(C.EMBREE_MAX_RETRIES):
        write_ray(ray, r, d, t0, t32 + C.EMBREE_TNEAR_REL * extent, tfar)
        call_embree(intersect, scene, ray)
        if load_u32(ray + GEOM_ID) == INVALID_ID:
            return INF, -1
        prim = np.int64(load_u32(ray + PRIM_ID))
        t32 = np.float64(load_f32(ray + TFAR))
        t = float64_hit(tris, prim, o, d, frame, ns, leaving)
        if t < INF:
            return t, ns + prim
    return INF, -1


@kernel
def float64_hit(tris, prim, o, d, frame, ns, leaving):
    """t > 0 where the ray meets Embree's primitive prim in float64 (the watertight test, or
    where float32 and float64 round an edge the ray grazes to different sides, the distance to
    the triangle's plane: the neighbour across the edge lies in it to rounding); inf for the
    surface the ray leaves or a hit behind the origin."""
    if ns + prim == leaving:
        return INF
    t = triangle_distance(tris, prim, o, frame)
    if t == INF:
        t = plane_t(tris, prim, o, d)
    if t > 0.0 and t < INF:
        return t
    return INF


@kernel
def embree_occluded(geometry, o, d, leaving, t_max):
    """Does a triangle lie on the ray before t_max, short of it by Embree's rounding (so the
    target itself, at t_max, does not count)? Starts past the surface the ray leaves as
    embree_first does."""
    return embree_occluded_in(geometry[15].ctypes.data, geometry[16].ctypes.data,
                              rayhit_address(geometry[STACK_SLOT]), geometry[0].shape[0],
                              geometry[6].shape[0], o, d, leaving, t_max)


@shared_kernel
def embree_occluded_in(fr_at, handles_at, ray, ns, nt, o, d, leaving, t_max):
    """embree_occluded on the memory it reads; called, as embree_first_in."""
    fr = carray(f64_pointer(fr_at), FRAME_SIZE)
    r, t0, t1, tnear, _, extent = query_span(fr, ns, nt, o, d, leaving, t_max)
    if not t0 <= t1:
        return False
    tfar = (t1 - t0) - C.EMBREE_TNEAR_REL * extent
    if not tfar > tnear:
        return False
    write_ray(ray, r, d, t0, tnear, tfar)
    call_embree(handle(handles_at, HANDLE_OCCLUDED), handle(handles_at, HANDLE_SCENE), ray)
    # rtcOccluded1 sets tfar to -inf on a hit.
    return load_f32(ray + TFAR) < 0.0
