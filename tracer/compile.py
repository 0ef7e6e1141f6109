"""Scene description -> CompiledScene: flat numpy arrays, integer codes and the feature set.

Parameters stop here: the kernels see arrays and integer codes, never dicts or strings.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

from . import constants as C
from . import embree
from .bvh import build_bvh
from .environment import environment_arrays
from .kernels import codes
from .meshes import degenerate
from .kernels import textures as T
from .scene import (Checkerboard, Conductor, Glass, ImageTexture, Mesh, Mirror, Plane, Scene, Sphere,
                    Triangle, _rgb)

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
    nee: bool  # next-event estimation requested, and there are lights (emissive spheres or triangles)
    triangles: bool = False
    bvh: bool = False  # spheres and triangles through a BVH rather than the linear loop
    triangle_lights: bool = False  # lights chosen by power (emissive triangles among them)
    thin_lens: bool = False  # camera.aperture_radius > 0 (else the pinhole)
    environment: bool = False  # radiance where rays leave the scene (a sky, sampled in NEE)
    embree: bool = False  # triangles through Embree (tracer.embree); the BVH then holds spheres only
    conductor: bool = False  # conductors, smooth or rough (kernels/bsdfs/conductor.py)
    rough_glass: bool = False  # glass with roughness > 0 (kernels/bsdfs/dielectric.py)
    checkerboard: bool = False  # checkerboard textures (kernels/textures.py)
    images: bool = False  # image textures

    def tag(self) -> str:
        names = {"spheres": "s", "planes": "p", "diffuse": "d", "mirror": "m", "glass": "g",
                 "emission": "e", "nee": "n", "triangles": "t", "bvh": "b", "triangle_lights": "l",
                 "thin_lens": "f", "environment": "v", "embree": "E",
                 "conductor": "c", "rough_glass": "r", "checkerboard": "k", "images": "i"}
        return "".join(c if getattr(self, n) else "_" for n, c in names.items())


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
    #: A hash of everything the kernel reads: equal keys render identically. Workers keep
    #: scenes by it, so a big scene travels to each worker once, not with every tile.
    key: str = ""

    def nbytes(self) -> int:
        """Bytes of the scene's arrays (what a worker holds)."""
        arrays = (self.fparams, self.iparams, *self.geometry, *self.materials)
        return int(sum(a.nbytes for a in arrays))


def content_key(features: Features, arrays) -> str:
    """BLAKE2 of the features and of every array's dtype, shape and bytes."""
    h = hashlib.blake2b(digest_size=16)
    h.update(features.tag().encode())
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes() if a.size else b"")
    return h.hexdigest()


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
    fp[codes.P_LENS_RIGHT:codes.P_LENS_RIGHT + 3] = right * cam.aperture_radius
    fp[codes.P_LENS_UP:codes.P_LENS_UP + 3] = up * cam.aperture_radius
    fp[codes.P_FOCUS] = cam.focus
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


def _triangles(scene: Scene, material_index):
    """(triangles (nt, 9), material (nt,), degenerate ones dropped, corner uvs (nt, 6)) of every
    triangle object."""
    parts, mats, uvs = [], [], []
    for o in scene.objects:
        if isinstance(o, (Triangle, Mesh)):
            t = o.triangles()
            parts.append(t.reshape(-1, 9))
            mats.append(np.full(len(t), material_index(o), dtype=np.int64))
            uvs.append(np.asarray(o.triangle_uvs(), dtype=np.float64).reshape(-1, 6))
    if not parts:
        return np.zeros((0, 9)), np.zeros(0, dtype=np.int64), 0, np.zeros((0, 6))
    tris, mat, uv = np.concatenate(parts), np.concatenate(mats), np.concatenate(uvs)
    bad = degenerate(tris.reshape(-1, 3, 3))
    return np.ascontiguousarray(tris[~bad]), mat[~bad], int(bad.sum()), np.ascontiguousarray(uv[~bad])


_FILTER = {"bilinear": T.FILTER_BILINEAR, "nearest": T.FILTER_NEAREST}
_WRAP = {"repeat": T.WRAP_REPEAT, "clamp": T.WRAP_CLAMP, "mirror": T.WRAP_MIRROR}


def _textures(materials) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(each material's albedo texture or -1, the constant albedo column, texture params,
    texels (n, 3) float32): one table row per texture, images one after another in texels."""
    tex_of = np.full(len(materials), -1, dtype=np.int64)
    albedo = np.zeros((len(materials), 3))
    rows, images, offset = [], [], 0
    for i, m in enumerate(materials):
        value = m.specular_reflectance if isinstance(m, Conductor) else getattr(m, "albedo", 1.0)
        if not isinstance(value, (Checkerboard, ImageTexture)):
            albedo[i] = _rgb(value)
            continue
        row = np.zeros(T.N_TEX_PARAMS)
        row[T.T_SCALE_U:T.T_SCALE_V + 1] = value.scale_uv()
        if isinstance(value, Checkerboard):
            row[T.T_KIND] = T.TEX_CHECKERBOARD
            row[T.T_COLOR0:T.T_COLOR0 + 3] = _rgb(value.color0)
            row[T.T_COLOR1:T.T_COLOR1 + 3] = _rgb(value.color1)
        else:
            px = value.texels()
            row[T.T_KIND] = T.TEX_IMAGE
            row[T.T_OFFSET], row[T.T_WIDTH], row[T.T_HEIGHT] = offset, px.shape[1], px.shape[0]
            row[T.T_FILTER], row[T.T_WRAP] = _FILTER[value.filter], _WRAP[value.wrap]
            images.append(px.reshape(-1, 3))
            offset += px.shape[0] * px.shape[1]
        # The constant column holds the texture's largest value (the roulette warning reads it).
        albedo[i] = (np.max(row[T.T_COLOR0:T.T_COLOR1 + 3]) if isinstance(value, Checkerboard)
                     else float(value.texels().max(initial=0.0)))
        tex_of[i] = len(rows)
        rows.append(row)
    params = np.array(rows, dtype=np.float64).reshape(-1, T.N_TEX_PARAMS)
    texels = (np.concatenate(images) if images else np.zeros((0, 3))).astype(np.float32)
    return tex_of, albedo, params, np.ascontiguousarray(texels)


def _lights(sphere_arr, sphere_mat, tris, tri_mat, emission, emissive, env_power=None):
    """Light tables: object ids, choice cdf and probability (by power: mean emission x emitting
    area, a triangle emitting from both sides), triangle areas; and each object's light index.
    With an environment (env_power not None) the choice tables have one more entry, last: the
    environment's (tracer.environment says how its power is estimated)."""
    ns = len(sphere_arr)
    sphere_lights = np.array([i for i, m in enumerate(sphere_mat) if emissive[m]], dtype=np.int64)
    tri_lights = np.flatnonzero(emissive[tri_mat]) if len(tri_mat) else np.zeros(0, dtype=np.int64)
    lights = np.concatenate([sphere_lights, ns + tri_lights]).astype(np.int64)
    sphere_light = np.full(ns, -1, dtype=np.int64)
    sphere_light[sphere_lights] = np.arange(len(sphere_lights))
    tri_light = np.full(len(tris), -1, dtype=np.int64)
    tri_light[tri_lights] = len(sphere_lights) + np.arange(len(tri_lights))
    t = tris[tri_lights].reshape(-1, 3, 3)
    tri_area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    area = np.concatenate([np.zeros(len(sphere_lights)), tri_area])
    power = np.concatenate([
        emission[sphere_mat[sphere_lights]].mean(axis=1) * 4.0 * math.pi * sphere_arr[sphere_lights, 3] ** 2,
        emission[tri_mat[tri_lights]].mean(axis=1) * 2.0 * tri_area]) if len(lights) else np.zeros(0)
    if env_power is not None:
        power = np.append(power, env_power)
    if len(power) and not (np.isfinite(power).all() and power.sum() > 0.0):
        power = np.ones(len(power))  # overflowing powers: choose uniformly, still unbiased
    prob = power / power.sum() if len(power) else power
    cdf = np.cumsum(prob)
    if len(cdf):
        cdf[-1] = 1.0
    return lights, sphere_light, tri_light, cdf, prob, area


def _scene_radius(scene: Scene, sphere_arr, tris) -> float:
    """Radius of the sphere around the bounding box of the bounded objects and the camera."""
    pts = np.concatenate([np.asarray(scene.camera.position, dtype=np.float64).reshape(1, 3),
                          sphere_arr[:, :3] - sphere_arr[:, 3:], sphere_arr[:, :3] + sphere_arr[:, 3:],
                          tris.reshape(-1, 3)])
    return 0.5 * float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))


def triangle_backend(tris: np.ndarray, backend: str | None = None) -> str:
    """'embree' or 'bvh' for these triangles: Embree where this process loads it and float32 keeps
    their precision (tracer.embree.precision_problem); backend forces one ('bvh' always works)."""
    if backend not in (None, "embree", "bvh"):
        raise ValueError("backend: must be 'embree', 'bvh' or None")
    if backend == "bvh" or len(tris) == 0:
        return "bvh"
    if backend == "embree":
        if not embree.available():
            raise embree.EmbreeUnavailable(embree.describe())
        return "embree"
    return "embree" if embree.available() and embree.precision_problem(tris) is None else "bvh"


def compile_scene(scene: Scene, backend: str | None = None,
                  sample_environment: bool = True) -> CompiledScene:
    """The scene's arrays and features. backend: what triangles trace through, 'embree' or 'bvh'
    (None: triangle_backend decides). sample_environment=False leaves the environment out of
    next-event estimation (found by BSDF sampling only): for measurements, not a scene option."""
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
    tris, tri_mat, dropped, tri_uvs = _triangles(scene, material_index)
    plane_frames = np.array([pl.uv_frame() for pl in planes], dtype=np.float64).reshape(-1, 9)

    kinds = np.array([codes.MAT_MIRROR if isinstance(m, Mirror) else
                      codes.MAT_ROUGH_GLASS if isinstance(m, Glass) and m.roughness > 0.0 else
                      codes.MAT_GLASS if isinstance(m, Glass) else
                      codes.MAT_CONDUCTOR if isinstance(m, Conductor) else codes.MAT_DIFFUSE
                      for m in materials], dtype=np.int64)
    # A conductor's specular_reflectance takes the albedo column: the reflectance that tints it.
    mat_tex, albedo, tex_params, texels = _textures(materials)
    if not (mat_tex >= 0).any():  # no texture: nothing to look up by uv
        plane_frames, tri_uvs = np.zeros((0, 9)), np.zeros((0, 6))
    emission = np.array([_rgb(m.emission) for m in materials], dtype=np.float64).reshape(-1, 3)
    ior = np.array([getattr(m, "ior", 1.0) for m in materials], dtype=np.float64)
    fresnel = np.array([codes.FRESNEL_SCHLICK if getattr(m, "fresnel", "exact") == "schlick"
                        else codes.FRESNEL_EXACT for m in materials], dtype=np.int64)
    emissive = np.array([bool(e.max() > 0.0) for e in emission], dtype=np.bool_)
    roughness = np.array([getattr(m, "roughness", 0.0) for m in materials], dtype=np.float64)
    cond = [m.complex_ior() if isinstance(m, Conductor) else ((0.0,) * 3, (1.0,) * 3) for m in materials]
    cond_eta = np.array([c[0] for c in cond], dtype=np.float64).reshape(-1, 3)
    cond_k = np.array([c[1] for c in cond], dtype=np.float64).reshape(-1, 3)

    sky = scene.environment
    env, env_power = environment_arrays(None if sky is None else sky.texels(),
                                        None if sky is None else sky.rotate,
                                        _scene_radius(scene, sphere_arr, tris), sample_environment)
    lights, sphere_light, tri_light, light_cdf, light_prob, light_area = _lights(
        sphere_arr, sphere_mat, tris, tri_mat, emission, emissive,
        None if sky is None else env_power)

    # Spheres and triangles through a BVH once there are enough of them (planes stay outside);
    # with Embree, triangles are Embree's and the BVH holds spheres alone.
    use_embree = triangle_backend(tris, backend) == "embree"
    bvh_tris = tris[:0] if use_embree else tris
    bounded = len(spheres) + len(bvh_tris)
    use_bvh = bounded >= C.BVH_MIN_OBJECTS
    if use_bvh:
        t3 = bvh_tris.reshape(-1, 3, 3)
        lo = np.concatenate([sphere_arr[:, :3] - sphere_arr[:, 3:], t3.min(axis=1)])
        hi = np.concatenate([sphere_arr[:, :3] + sphere_arr[:, 3:], t3.max(axis=1)])
        bvh = build_bvh(lo, hi)
    else:
        bvh = (np.zeros((0, 6)), np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64))

    present = set(kinds.tolist())
    triangle_lights = bool(np.any(tri_light >= 0))
    # Surfaces next-event estimation samples lights from: diffuse and rough ones.
    glossy = (kinds == codes.MAT_ROUGH_GLASS) | ((kinds == codes.MAT_CONDUCTOR) & (roughness > 0.0))
    features = Features(
        spheres=bool(spheres), planes=bool(planes),
        diffuse=codes.MAT_DIFFUSE in present, mirror=codes.MAT_MIRROR in present,
        glass=codes.MAT_GLASS in present, emission=bool(emissive.any()),
        nee=r.integrator == "nee" and (len(lights) > 0 or env_power > 0.0)
            and (codes.MAT_DIFFUSE in present or bool(glossy.any())),
        triangles=len(tris) > 0, bvh=use_bvh, triangle_lights=triangle_lights,
        thin_lens=scene.camera.aperture_radius > 0.0, environment=sky is not None, embree=use_embree,
        conductor=codes.MAT_CONDUCTOR in present, rough_glass=codes.MAT_ROUGH_GLASS in present,
        checkerboard=bool(np.any(tex_params[:, T.T_KIND] == T.TEX_CHECKERBOARD)),
        images=bool(np.any(tex_params[:, T.T_KIND] == T.TEX_IMAGE)))

    ip = np.zeros(codes.N_INT_PARAMS, dtype=np.int64)
    ip[codes.I_WIDTH], ip[codes.I_HEIGHT] = r.width, r.height
    ip[codes.I_SAMPLER] = _SAMPLER[r.sampler.value]
    ip[codes.I_DIFFUSE] = _DIFFUSE[r.diffuse_sampling.value]
    ip[codes.I_RR_MODE] = _ROULETTE[r.russian_roulette.mode.value]
    ip[codes.I_RR_START] = r.russian_roulette.start_depth
    ip[codes.I_MAX_DEPTH] = r.max_depth
    ip[codes.I_SEED_KEY] = np.uint64(seed_key(r.seed)).view(np.int64)
    ip[codes.I_LENS_DIM] = C.DIM_FIRST_BOUNCE + r.max_depth * C.DIMS_PER_BOUNCE
    ip[codes.I_USES] = ((codes.USES_NEE if features.nee else 0)
                        | (codes.USES_THIN_LENS if features.thin_lens else 0)
                        | (codes.USES_ENVIRONMENT if features.environment else 0)
                        | (codes.USES_LIGHT_POWER if features.triangle_lights or features.environment
                           else 0))

    # Albedos a path can meet again and again: every diffuse surface; mirrors only where two or
    # more objects are mirrors (a convex shape never reflects a ray back onto itself; a mesh's
    # triangles count one by one: a concave mirror mesh does).
    object_kinds = kinds[np.concatenate([sphere_mat, plane_mat, tri_mat])]
    chained = kinds == codes.MAT_DIFFUSE
    if np.count_nonzero(object_kinds == codes.MAT_MIRROR) >= 2:
        chained |= kinds == codes.MAT_MIRROR
    scattering = albedo[chained]
    warning = fixed_roulette_warning(scene, float(scattering.max()) if scattering.size else 0.0)
    dropped_warning = (f"dropped {dropped} degenerate triangles (zero area or NaN)" if dropped else None)
    fparams = _camera(scene)
    geometry = (sphere_arr, sphere_mat, sphere_light, plane_arr, plane_mat, lights,
                tris, tri_mat, tri_light, light_cdf, light_prob, light_area, *bvh,
                embree.frame(tris) if use_embree else np.zeros(0),
                np.zeros(embree.HANDLE_SIZE if use_embree else 0, dtype=np.int64), *env)
    mats = (kinds, albedo, emission, ior, fresnel, emissive, roughness, cond_eta, cond_k,
            mat_tex, tex_params, texels, plane_frames, tri_uvs)
    return CompiledScene(
        width=r.width, height=r.height, spp=r.spp, features=features,
        fparams=fparams, iparams=ip, geometry=geometry, materials=mats,
        warnings=tuple(w for w in (warning, dropped_warning) if w),
        key=content_key(features, (fparams, ip, *geometry, *mats)))
