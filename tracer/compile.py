"""Scene description -> CompiledScene: flat numpy arrays, integer codes and the feature set.

Parameters stop here: the kernels see arrays and integer codes, never dicts or strings.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kernels import codes
from .scene import Glass, Mirror, Plane, Scene, Sphere, _rgb

_MASK64 = (1 << 64) - 1


def _mix64(z: int) -> int:
    """SplitMix64's finaliser in Python (the same function as kernels.sampling.mix64)."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    return z ^ (z >> 31)


def seed_key(seed: int) -> int:
    return _mix64((seed + 0x9E3779B97F4A7C15) & _MASK64)


@dataclass(frozen=True)
class Features:
    """What a scene uses. The kernel is specialised on it: absent features cost nothing."""
    spheres: bool
    planes: bool
    diffuse: bool
    mirror: bool
    glass: bool
    emission: bool
    nee: bool  # next-event estimation requested, and there are emissive spheres to sample

    def tag(self) -> str:
        names = ("spheres", "planes", "diffuse", "mirror", "glass", "emission", "nee")
        return "".join(n[0] if getattr(self, n) else "_" for n in names)


@dataclass(frozen=True)
class CompiledScene:
    """Everything a worker needs to render any tile of a scene; small and picklable."""
    width: int
    height: int
    spp: int
    features: Features
    fparams: np.ndarray
    iparams: np.ndarray
    geometry: tuple
    materials: tuple
    #: Warnings about the scene worth showing the user (e.g. infinite-variance roulette).
    warnings: tuple[str, ...] = ()


def _normalized(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _camera(scene: Scene) -> np.ndarray:
    cam, r = scene.camera, scene.render
    forward = _normalized(np.subtract(cam.look_at, cam.position))
    right = _normalized(np.cross(forward, cam.up))
    up = np.cross(right, forward)
    tan_half = math.tan(math.radians(cam.fov) / 2.0)
    fp = np.zeros(codes.N_FLOAT_PARAMS)
    fp[codes.P_CAM_POS:codes.P_CAM_POS + 3] = cam.position
    fp[codes.P_CAM_RIGHT:codes.P_CAM_RIGHT + 3] = right * tan_half
    fp[codes.P_CAM_UP:codes.P_CAM_UP + 3] = up * tan_half * r.height / r.width
    fp[codes.P_CAM_FORWARD:codes.P_CAM_FORWARD + 3] = forward
    fp[codes.P_RR_STOP] = r.russian_roulette.stop_probability
    return fp


_SAMPLER = {"random": codes.SAMPLER_RANDOM, "halton": codes.SAMPLER_HALTON,
            "painterly": codes.SAMPLER_PAINTERLY, "sobol": codes.SAMPLER_SOBOL}
_DIFFUSE = {"cosine": codes.DIFFUSE_COSINE, "uniform": codes.DIFFUSE_UNIFORM}
_ROULETTE = {"throughput": codes.ROULETTE_THROUGHPUT, "fixed": codes.ROULETTE_FIXED}


def fixed_roulette_warning(scene: Scene, max_albedo: float) -> str | None:
    """The fixed roulette survives with s = 1 - stop and divides by s: the second moment of a
    path of k bounces grows like (albedo^2 / s)^k, infinite once albedo > sqrt(s)."""
    rr = scene.render.russian_roulette
    if rr.mode != "fixed":
        return None
    limit = math.sqrt(1.0 - rr.stop_probability)
    if max_albedo <= limit:
        return None
    return (f"render.russian_roulette: fixed roulette with stop_probability {rr.stop_probability:g} "
            f"has infinite variance for albedo above {limit:.3f}; this scene has albedo "
            f"{max_albedo:.3f}. The image still converges in mean, but its noise never settles: "
            f"use mode 'throughput'.")


def compile_scene(scene: Scene) -> CompiledScene:
    r = scene.render
    materials: list = []
    index: dict[int, int] = {}

    def material_index(obj) -> int:
        m = scene.material_of(obj)
        if id(m) not in index:
            index[id(m)] = len(materials)
            materials.append(m)
        return index[id(m)]

    spheres = [o for o in scene.objects if isinstance(o, Sphere)]
    planes = [o for o in scene.objects if isinstance(o, Plane)]
    sphere_arr = np.array([[*s.center, s.radius] for s in spheres], dtype=np.float64).reshape(-1, 4)
    sphere_mat = np.array([material_index(s) for s in spheres], dtype=np.int64)
    plane_arr = np.zeros((len(planes), 4))
    for j, pl in enumerate(planes):
        n = _normalized(pl.normal)
        plane_arr[j] = (*n, float(np.dot(n, pl.point)))
    plane_mat = np.array([material_index(p) for p in planes], dtype=np.int64)

    kinds = np.array([codes.MAT_MIRROR if isinstance(m, Mirror) else
                      codes.MAT_GLASS if isinstance(m, Glass) else codes.MAT_DIFFUSE
                      for m in materials], dtype=np.int64)
    albedo = np.array([_rgb(getattr(m, "albedo", 1.0)) for m in materials], dtype=np.float64).reshape(-1, 3)
    emission = np.array([_rgb(m.emission) for m in materials], dtype=np.float64).reshape(-1, 3)
    ior = np.array([getattr(m, "ior", 1.0) for m in materials], dtype=np.float64)
    fresnel = np.array([codes.FRESNEL_SCHLICK if getattr(m, "fresnel", "exact") == "schlick"
                        else codes.FRESNEL_EXACT for m in materials], dtype=np.int64)
    emissive = np.array([bool(e.max() > 0.0) for e in emission], dtype=np.bool_)

    lights = np.array([i for i, m in enumerate(sphere_mat) if emissive[m]], dtype=np.int64)
    sphere_light = np.full(len(spheres), -1, dtype=np.int64)
    sphere_light[lights] = np.arange(len(lights))

    present = set(kinds.tolist())
    features = Features(
        spheres=bool(spheres), planes=bool(planes),
        diffuse=codes.MAT_DIFFUSE in present, mirror=codes.MAT_MIRROR in present,
        glass=codes.MAT_GLASS in present, emission=bool(emissive.any()),
        nee=r.integrator == "nee" and len(lights) > 0 and codes.MAT_DIFFUSE in present)

    ip = np.zeros(codes.N_INT_PARAMS, dtype=np.int64)
    ip[codes.I_WIDTH], ip[codes.I_HEIGHT] = r.width, r.height
    ip[codes.I_SAMPLER] = _SAMPLER[r.sampler.value]
    ip[codes.I_DIFFUSE] = _DIFFUSE[r.diffuse_sampling.value]
    ip[codes.I_RR_MODE] = _ROULETTE[r.russian_roulette.mode.value]
    ip[codes.I_RR_START] = r.russian_roulette.start_depth
    ip[codes.I_MAX_DEPTH] = r.max_depth
    ip[codes.I_SEED_KEY] = np.uint64(seed_key(r.seed)).view(np.int64)

    # Albedos a path can meet again and again: every diffuse surface; mirrors only where two or
    # more objects are mirrors (a convex shape never reflects a ray back onto itself).
    object_kinds = kinds[np.concatenate([sphere_mat, plane_mat])]
    chained = kinds == codes.MAT_DIFFUSE
    if np.count_nonzero(object_kinds == codes.MAT_MIRROR) >= 2:
        chained |= kinds == codes.MAT_MIRROR
    scattering = albedo[chained]
    warning = fixed_roulette_warning(scene, float(scattering.max()) if scattering.size else 0.0)
    return CompiledScene(
        width=r.width, height=r.height, spp=r.spp, features=features,
        fparams=_camera(scene), iparams=ip,
        geometry=(sphere_arr, sphere_mat, sphere_light, plane_arr, plane_mat, lights),
        materials=(kinds, albedo, emission, ior, fresnel, emissive),
        warnings=tuple(w for w in (warning,) if w))
