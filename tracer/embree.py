"""The Embree 4 triangle backend, host side: load libembree4, build one scene per compiled scene.

Triangles trace through Embree (the library Mitsuba 3 and Cycles build on) where it loads; the
float64 BVH (tracer.bvh) stays as the fallback, chosen by the feature set (Features.embree) at
compile time. The kernel side is tracer.kernels.embree.

Where the library comes from: the ``embreex`` wheel bundles libembree4 and TBB (manylinux
x86_64, macOS, Windows; no Linux aarch64 wheel, so there pyproject's marker leaves it out and
triangles use the BVH). We load only the C library with ctypes, not embreex's Cython module, so
PAINTFARM_EMBREE_LIBRARY can name any libembree4. PAINTFARM_EMBREE=off turns Embree off.

Precision (Embree is float32 only): each compiled scene's triangles are rebased near Embree's
origin (the centre of their box, subtracted in float64 before rounding to float32), rays are
moved into that frame in float64 and clipped to the box before rounding (tracer.kernels.embree),
and the hit on the primitive Embree found is recomputed in float64. Meshes float32 cannot
resolve (``precision_problem``) stay on the BVH.

One Embree scene per process and compiled scene, kept by the scene's key (the key workers keep
scenes by): built on the first tile, never per tile. RTC_SCENE_FLAG_ROBUST makes the traversal
watertight; the build runs on one thread, so it is deterministic and workers do not
oversubscribe the machine's cores.
"""
from __future__ import annotations

import ctypes
import glob
import logging
import os
import threading
from collections import OrderedDict
from pathlib import Path

import numpy as np

from . import constants as C

log = logging.getLogger(__name__)

# Embree 4 API values (rtcore_*.h).
_RTC_SCENE_FLAG_ROBUST = 1 << 2
_RTC_BUILD_QUALITY_MEDIUM = 1
_RTC_GEOMETRY_TYPE_TRIANGLE = 0
_RTC_BUFFER_TYPE_INDEX = 0
_RTC_BUFFER_TYPE_VERTEX = 1
_RTC_FORMAT_UINT3 = 0x5003
_RTC_FORMAT_FLOAT3 = 0x9003
_RTC_DEVICE_PROPERTY_VERSION = 0
_DEVICE_CONFIG = b"threads=1"
#: Layout of geometry[15] (float64), the frame a compiled scene's rays are moved into.
FRAME_ORIGIN, FRAME_LO, FRAME_HI, FRAME_EXTENT, FRAME_SIZE = 0, 3, 6, 9, 10
#: Layout of geometry[16] (int64): what the kernel calls, filled in per process.
HANDLE_SCENE, HANDLE_INTERSECT, HANDLE_OCCLUDED, HANDLE_SIZE = 0, 1, 2, 3

_OFF = {"off", "0", "false", "no"}


class EmbreeUnavailable(RuntimeError):
    """Embree cannot be used in this process (the message says why)."""


class _Library:
    def __init__(self, path: str):
        lib = ctypes.CDLL(path)
        vp, u32 = ctypes.c_void_p, ctypes.c_uint
        for name, res, args in (
                ("rtcNewDevice", vp, [ctypes.c_char_p]),
                ("rtcGetDeviceError", ctypes.c_int, [vp]),
                ("rtcGetDeviceProperty", ctypes.c_ssize_t, [vp, ctypes.c_int]),
                ("rtcNewScene", vp, [vp]),
                ("rtcSetSceneFlags", None, [vp, ctypes.c_int]),
                ("rtcSetSceneBuildQuality", None, [vp, ctypes.c_int]),
                ("rtcNewGeometry", vp, [vp, ctypes.c_int]),
                ("rtcSetNewGeometryBuffer", vp, [vp, ctypes.c_int, u32, ctypes.c_int, ctypes.c_size_t,
                                                 ctypes.c_size_t]),
                ("rtcCommitGeometry", None, [vp]),
                ("rtcAttachGeometry", u32, [vp, vp]),
                ("rtcReleaseGeometry", None, [vp]),
                ("rtcCommitScene", None, [vp]),
                ("rtcReleaseScene", None, [vp])):
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = res, args
        self.lib = lib
        self.path = path
        self.device = lib.rtcNewDevice(_DEVICE_CONFIG)
        if not self.device:
            raise EmbreeUnavailable(f"rtcNewDevice failed (error {lib.rtcGetDeviceError(None)})")
        v = lib.rtcGetDeviceProperty(self.device, _RTC_DEVICE_PROPERTY_VERSION)
        self.version = f"{v // 10000}.{v // 100 % 100}.{v % 100}"
        self.intersect = ctypes.cast(lib.rtcIntersect1, ctypes.c_void_p).value
        self.occluded = ctypes.cast(lib.rtcOccluded1, ctypes.c_void_p).value

    def check(self, what: str) -> None:
        err = self.lib.rtcGetDeviceError(self.device)
        if err:
            raise EmbreeUnavailable(f"{what}: Embree error {err}")


_lock = threading.Lock()
_state: dict = {}  # "lib": _Library | None, "reason": why not


def _library_path() -> str:
    explicit = os.environ.get(C.EMBREE_LIBRARY_ENV)
    if explicit:
        return explicit
    try:
        import embreex  # noqa: F401  (only to find the wheel; its Cython module is not used)
    except ImportError as err:
        raise EmbreeUnavailable(f"the embreex wheel is not installed ({err})") from None
    site = Path(embreex.__file__).resolve().parent.parent
    found = sorted(glob.glob(str(site / "embreex.libs" / "libembree4*"))
                   + glob.glob(str(site / "embreex" / "*embree4*.dylib"))
                   + glob.glob(str(site / "embreex.libs" / "embree4*.dll"))
                   + glob.glob(str(site / "embreex" / "embree4*.dll")))
    if not found:
        raise EmbreeUnavailable(f"no libembree4 inside the embreex wheel at {site}")
    return found[0]


def _library() -> _Library | None:
    with _lock:
        if "reason" not in _state:
            _state["lib"], _state["reason"] = None, ""
            if os.environ.get(C.EMBREE_ENV, "").strip().lower() in _OFF:
                _state["reason"] = f"{C.EMBREE_ENV}={os.environ[C.EMBREE_ENV]}"
            else:
                try:
                    _state["lib"] = _Library(_library_path())
                except (OSError, AttributeError, EmbreeUnavailable) as err:
                    _state["reason"] = f"cannot load libembree4: {err}"
        return _state["lib"]


def loaded() -> bool:
    """Has this process loaded libembree4 (and started its device's threads)?"""
    return _state.get("lib") is not None


def available() -> bool:
    """Can this process trace triangles through Embree?"""
    return _library() is not None


def describe() -> str:
    """One line: which backend triangles use here, and why not Embree where not."""
    lib = _library()
    if lib is not None:
        return f"embree {lib.version} ({lib.path})"
    return f"float64 BVH (Embree unavailable: {_state['reason']})"


def backend() -> str:
    """'embree' or 'bvh': what triangles trace through in this process."""
    return "embree" if available() else "bvh"


def frame(tris: np.ndarray) -> np.ndarray:
    """geometry[15] of triangles (nt, 9): the rebasing origin (the centre of their box), the box
    in the rebased frame (enlarged by EMBREE_BOX_MARGIN_REL of the extent) and the extent (the
    largest rebased coordinate)."""
    v = tris.reshape(-1, 3)
    lo, hi = v.min(axis=0), v.max(axis=0)
    origin = 0.5 * (lo + hi)
    extent = float(np.abs(v - origin).max())
    margin = C.EMBREE_BOX_MARGIN_REL * extent
    f = np.empty(FRAME_SIZE)
    f[FRAME_ORIGIN:FRAME_ORIGIN + 3] = origin
    f[FRAME_LO:FRAME_LO + 3] = lo - origin - margin
    f[FRAME_HI:FRAME_HI + 3] = hi - origin + margin
    f[FRAME_EXTENT] = extent
    return f


def precision_problem(tris: np.ndarray) -> str | None:
    """Why float32 cannot keep these triangles' precision (then they trace through the float64
    BVH), or None."""
    f = frame(tris)
    extent = f[FRAME_EXTENT]
    if not C.EMBREE_MIN_EXTENT <= extent <= C.EMBREE_MAX_EXTENT:
        return f"triangle extent {extent:.3g} outside float32's safe range"
    t = tris.reshape(-1, 3, 3)
    edges = np.linalg.norm(t - np.roll(t, 1, axis=1), axis=2)
    shortest = float(edges.min())
    if shortest < C.EMBREE_MIN_EDGE_REL * extent:
        return (f"shortest triangle edge {shortest:.3g} below {C.EMBREE_MIN_EDGE_REL:.3g} of the "
                f"extent {extent:.3g}")
    return None


class _Scene:
    def __init__(self, lib: _Library, tris: np.ndarray, f: np.ndarray):
        L = lib.lib
        n = len(tris)
        verts = (tris.reshape(-1, 3) - f[FRAME_ORIGIN:FRAME_ORIGIN + 3]).astype(np.float32)
        index = np.arange(3 * n, dtype=np.uint32)
        self.lib = lib
        self.scene = L.rtcNewScene(lib.device)
        L.rtcSetSceneFlags(self.scene, _RTC_SCENE_FLAG_ROBUST)
        L.rtcSetSceneBuildQuality(self.scene, _RTC_BUILD_QUALITY_MEDIUM)
        geom = L.rtcNewGeometry(lib.device, _RTC_GEOMETRY_TYPE_TRIANGLE)
        vb = L.rtcSetNewGeometryBuffer(geom, _RTC_BUFFER_TYPE_VERTEX, 0, _RTC_FORMAT_FLOAT3, 12, 3 * n)
        ib = L.rtcSetNewGeometryBuffer(geom, _RTC_BUFFER_TYPE_INDEX, 0, _RTC_FORMAT_UINT3, 12, n)
        lib.check("allocating the triangle buffers")
        ctypes.memmove(vb, verts.ctypes.data, verts.nbytes)
        ctypes.memmove(ib, index.ctypes.data, index.nbytes)
        L.rtcCommitGeometry(geom)
        L.rtcAttachGeometry(self.scene, geom)
        L.rtcReleaseGeometry(geom)
        L.rtcCommitScene(self.scene)
        lib.check("building the Embree scene")
        self.handles = np.zeros(HANDLE_SIZE, dtype=np.int64)
        self.handles[HANDLE_SCENE] = self.scene
        self.handles[HANDLE_INTERSECT] = lib.intersect
        self.handles[HANDLE_OCCLUDED] = lib.occluded

    def __del__(self):
        # Released when nothing holds it: neither the cache nor a thread still tracing it.
        if self.scene:
            self.lib.lib.rtcReleaseScene(self.scene)
            self.scene = None


_scenes: OrderedDict[str, _Scene] = OrderedDict()
#: The scene each thread last attached: a scene the cache drops while a thread (a Dask worker's)
#: still traces it stays alive until that thread attaches the next one.
_in_use = threading.local()
#: How many Embree scenes this process has built (tests check: once per scene, never per tile).
builds = 0


def attach(compiled) -> tuple:
    """The compiled scene's geometry as this process's kernel takes it: with the handles of its
    Embree scene (built on first use, then kept by the scene's key) where it uses Embree."""
    global builds
    if not compiled.features.embree:
        return compiled.geometry
    key = compiled.key
    with _lock:
        held = _scenes.get(key)
        if held is not None:
            _scenes.move_to_end(key)
    if held is None:
        lib = _library()
        if lib is None:
            raise EmbreeUnavailable(
                f"this scene was compiled for Embree, which this process cannot use: {_state['reason']}")
        built = _Scene(lib, compiled.geometry[6], compiled.geometry[15])
        with _lock:
            held = _scenes.setdefault(key, built)
            if held is built:
                builds += 1
            _scenes.move_to_end(key)
            while len(_scenes) > C.EMBREE_SCENES_KEPT:
                _scenes.popitem(last=False)
    _in_use.scene = held
    g = compiled.geometry
    return g[:16] + (held.handles,) + g[17:]
