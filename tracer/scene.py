"""The scene format: a typed, validated description of what to render (the user-facing contract).

A scene is JSON. Unknown keys are errors, NaN and Infinity are errors, and every error names the
field path and the rule, e.g. ``objects[3].radius: must be > 0``. Whatever a scene leaves out
gets the default documented on its field here and in docs/scene-format.md (tests/test_docs.py
fails when a field of the schema is missing there).
"""
from __future__ import annotations

import json
import math
import re
from enum import Enum
from pathlib import Path
from typing import Annotated, Literal, Optional, Union

import numpy as np
from pydantic import (BaseModel, ConfigDict, Discriminator, Field, PrivateAttr, Tag, ValidationError,
                      ValidationInfo, field_validator, model_validator)

from . import constants as C
from . import environment as env_files
from . import meshes

Vec3 = tuple[float, float, float]
#: A colour: one number for grey, or [r, g, b].
Color = Union[float, tuple[float, float, float]]

BUILTIN_SCENES = Path(__file__).parent / "scenes"
DEFAULT_SCENE = "smallpaint.json"


class SceneError(ValueError):
    """A scene failed validation. ``errors`` holds one ``"path: rule"`` line per problem."""

    def __init__(self, errors: list[str]):
        self.errors = errors
        super().__init__("; ".join(errors))


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


def _rgb(c: Color) -> Vec3:
    return (float(c),) * 3 if isinstance(c, (int, float)) else tuple(float(x) for x in c)


def _check_albedo(c: Color) -> Color:
    if any(not 0.0 <= x <= 1.0 for x in _rgb(c)):
        raise ValueError("albedo must lie in [0, 1]")
    return c


def _check_emission(c: Color) -> Color:
    if any(x < 0.0 for x in _rgb(c)):
        raise ValueError("emission must be >= 0")
    if any(x > C.MAX_EMISSION for x in _rgb(c)):
        raise ValueError(f"emission must be <= {C.MAX_EMISSION:g} (its square must stay finite)")
    return c


def _check_coordinates(v: Vec3) -> Vec3:
    if any(abs(x) > C.MAX_COORDINATE for x in v):
        raise ValueError(f"coordinates must lie within +-{C.MAX_COORDINATE:g}")
    return v


def _norm(v: Vec3) -> float:
    return math.sqrt(sum(x * x for x in v))


def _check_scale(v):
    for x in (v if isinstance(v, tuple) else (v,)):
        if not C.MIN_TEXTURE_SCALE <= abs(x) <= C.MAX_TEXTURE_SCALE:
            raise ValueError(f"must have magnitude in [{C.MIN_TEXTURE_SCALE:g}, "
                             f"{C.MAX_TEXTURE_SCALE:g}]")
    return v


class Checkerboard(_Strict):
    """Mitsuba 3.9.1's checkerboard: color0 where frac(u') > 1/2 and frac(v') > 1/2 agree, else
    color1, (u', v') = scale * (u, v)."""
    texture: Literal["checkerboard"]
    color0: Color = 0.4
    color1: Color = 0.2
    #: One factor for u and v, or [su, sv] (Mitsuba's to_uv scale).
    scale: Union[float, tuple[float, float]] = 1.0
    _colors = field_validator("color0", "color1")(lambda v: _check_albedo(v))
    _scale = field_validator("scale")(lambda v: _check_scale(v))

    def scale_uv(self) -> tuple[float, float]:
        return (float(self.scale),) * 2 if isinstance(self.scale, (int, float)) else self.scale


class ImageTexture(_Strict):
    """An image file (OpenImageIO: PNG, JPEG, EXR, HDR, TIFF...), relative to the scene's folder
    like a mesh file; (u', v') = scale * (u, v), (0, 0) its top-left corner. 8- and 16-bit
    images are sRGB-decoded unless raw; float images are linear. Alpha is dropped, grey is
    spread to RGB. Values outside [0, 1] are an error (a reflectance). The texels are kept on
    the validated object, so compiling never reads a file."""
    texture: Literal["image"]
    file: str
    scale: Union[float, tuple[float, float]] = 1.0
    filter: Literal["bilinear", "nearest"] = "bilinear"
    wrap: Literal["repeat", "clamp", "mirror"] = "repeat"
    raw: bool = False
    _scale = field_validator("scale")(lambda v: _check_scale(v))
    _texels: np.ndarray = PrivateAttr(default_factory=lambda: np.zeros((1, 1, 3), np.float32))

    @model_validator(mode="after")
    def _load(self, info: ValidationInfo) -> "ImageTexture":
        from . import textures  # OpenImageIO: only scenes with images pay for the import
        base_dir = (info.context or {}).get("base_dir")
        if base_dir is None:
            raise ValueError("file: image files are only allowed in scene files, batch "
                             "submissions and jobs posted with their files (multipart)")
        try:
            self._texels = textures.load_image(Path(base_dir), self.file, self.raw)
        except ValueError as err:
            raise ValueError(f"file: {err}") from None
        return self

    def scale_uv(self) -> tuple[float, float]:
        return (float(self.scale),) * 2 if isinstance(self.scale, (int, float)) else self.scale

    def texels(self) -> np.ndarray:
        """(height, width, 3) float32 linear RGB, row 0 the image's top."""
        return self._texels


Texture = Annotated[Union[Checkerboard, ImageTexture], Field(discriminator="texture")]
#: A reflectance: a colour (one number or [r, g, b], in [0, 1]) or a texture.
Reflectance = Annotated[Union[Annotated[Color, Tag("color")], Annotated[Texture, Tag("texture")]],
                        Discriminator(lambda v: "texture" if isinstance(v, dict) or
                                      isinstance(v, (Checkerboard, ImageTexture)) else "color")]


def _check_reflectance(c):
    return c if isinstance(c, (Checkerboard, ImageTexture)) else _check_albedo(c)


class _Material(_Strict):
    #: Radiance emitted from both sides of the surface. Default 0 (not a light).
    emission: Color = 0.0
    _emission = field_validator("emission")(_check_emission)


class Diffuse(_Material):
    """Lambertian reflector: BRDF albedo/pi (albedo a colour or a texture)."""
    type: Literal["diffuse"]
    albedo: Reflectance = 0.5
    _albedo = field_validator("albedo")(_check_reflectance)


class Mirror(_Material):
    """Perfect specular reflector, tinted by albedo (a colour or a texture)."""
    type: Literal["mirror"]
    albedo: Reflectance = 1.0
    _albedo = field_validator("albedo")(_check_reflectance)


class Fresnel(str, Enum):
    exact = "exact"
    schlick = "schlick"


class Glass(_Material):
    """Dielectric: Snell refraction, Fresnel reflection, total internal reflection; smooth, or
    rough (GGX microfacets, Mitsuba's roughdielectric) when roughness > 0."""
    type: Literal["glass"]
    ior: float = Field(1.5, gt=0.0, le=C.MAX_IOR)
    fresnel: Fresnel = Fresnel.exact
    #: GGX alpha of the rough dielectric (Mitsuba's roughdielectric ``alpha``); 0: smooth.
    roughness: float = Field(0.0, ge=0.0, le=C.MAX_ROUGHNESS)

    @model_validator(mode="after")
    def _schlick_smooth_only(self) -> "Glass":
        if self.roughness > 0.0 and self.fresnel == Fresnel.schlick:
            raise ValueError("fresnel: 'schlick' is for smooth glass only (roughness 0); rough "
                             "glass uses the exact Fresnel term of each microfacet")
        return self


#: Named conductors (``preset``): Mitsuba 3.9.1's measured spectral IORs of its materials "Au",
#: "Ag", "Cu", "Al", as its scalar_rgb variant converts them to RGB (mi.traverse of a conductor
#: with that ``material``; tests/data/make_bsdf_table.py's environment).
CONDUCTOR_PRESETS = {
    "gold": ((0.143036, 0.375307, 1.44205), (3.983, 2.38556, 1.60336)),
    "silver": ((0.155276, 0.116728, 0.138388), (4.82835, 3.12222, 2.1469)),
    "copper": ((0.201005, 0.92375, 1.10222), (3.91326, 2.45305, 2.14209)),
    "aluminium": ((1.6575, 0.880405, 0.521244), (9.22381, 6.2695, 4.837)),
}


class Conductor(_Material):
    """A metal: exact Fresnel reflectance of the complex IOR eta + i k (per channel), smooth or
    rough (GGX alpha = roughness, Mitsuba's conductor / roughconductor). The default (eta 0,
    k 1, Mitsuba's material "none") reflects everything."""
    type: Literal["conductor"]
    eta: Optional[Color] = None
    k: Optional[Color] = None
    #: One of CONDUCTOR_PRESETS' names, instead of eta and k.
    preset: Optional[Literal["gold", "silver", "copper", "aluminium"]] = None
    #: GGX alpha (Mitsuba's roughconductor ``alpha``); 0: a smooth conductor.
    roughness: float = Field(0.0, ge=0.0, le=C.MAX_ROUGHNESS)
    specular_reflectance: Reflectance = 1.0
    _spec = field_validator("specular_reflectance")(_check_reflectance)

    @field_validator("eta", "k")
    @classmethod
    def _non_negative(cls, v):
        if v is not None and any(not 0.0 <= x <= C.MAX_IOR for x in _rgb(v)):
            raise ValueError(f"must lie in [0, {C.MAX_IOR:g}]")
        return v

    @model_validator(mode="after")
    def _preset_or_ior(self) -> "Conductor":
        if self.preset is not None and (self.eta is not None or self.k is not None):
            raise ValueError("preset: give either preset or eta and k, not both")
        return self

    def complex_ior(self) -> tuple[Vec3, Vec3]:
        """(eta, k) per channel."""
        if self.preset is not None:
            return CONDUCTOR_PRESETS[self.preset]
        return _rgb(0.0 if self.eta is None else self.eta), _rgb(1.0 if self.k is None else self.k)


Material = Annotated[Union[Diffuse, Mirror, Glass, Conductor], Field(discriminator="type")]
#: An object's material: a name from ``materials`` or an inline material.
MaterialRef = Annotated[Union[Annotated[str, Tag("name")], Annotated[Material, Tag("inline")]],
                        Discriminator(lambda v: "name" if isinstance(v, str) else "inline")]


class Sphere(_Strict):
    type: Literal["sphere"]
    center: Vec3
    radius: float = Field(gt=0.0, le=C.MAX_COORDINATE)
    material: MaterialRef
    _center = field_validator("center")(_check_coordinates)


class Plane(_Strict):
    type: Literal["plane"]
    point: Vec3
    normal: Vec3
    material: MaterialRef
    #: Texture u direction, projected onto the plane (default [1, 0, 0], or [0, 1, 0] when
    #: |normal.x| > 0.9); v runs along normal x u.
    u_axis: Optional[Vec3] = None
    _point = field_validator("point")(_check_coordinates)

    @model_validator(mode="after")
    def _u_axis_in_plane(self) -> "Plane":
        if self.u_axis is not None:
            n = np.asarray(self.normal, float) / _norm(self.normal)
            a = np.asarray(self.u_axis, float)
            t = a - np.dot(a, n) * n
            if not np.linalg.norm(t) > 1e-9 * max(np.linalg.norm(a), 1e-300):
                raise ValueError("u_axis: must not be parallel to the normal")
        return self

    def uv_frame(self) -> np.ndarray:
        """(point, t, b): u = (p - point) . t, v = (p - point) . b."""
        n = np.asarray(self.normal, float) / _norm(self.normal)
        a = np.asarray(self.u_axis if self.u_axis is not None else
                       ((0.0, 1.0, 0.0) if abs(n[0]) > 0.9 else (1.0, 0.0, 0.0)), float)
        t = a - np.dot(a, n) * n
        t /= np.linalg.norm(t)
        return np.concatenate([np.asarray(self.point, float), t, np.cross(n, t)])

    @field_validator("normal")
    @classmethod
    def _nonzero(cls, v: Vec3) -> Vec3:
        n = _norm(v)
        if not (n > 0.0 and math.isfinite(n)):
            raise ValueError("must be a non-zero, finite vector")
        return v


class Transform(_Strict):
    """Applied to a mesh's vertices in this order: scale, rotate, translate."""
    #: One factor for every axis, or [sx, sy, sz]; each non-zero.
    scale: Union[float, Vec3] = 1.0
    #: Degrees about X, then Y, then Z (right-handed).
    rotate: Vec3 = (0.0, 0.0, 0.0)
    translate: Vec3 = (0.0, 0.0, 0.0)
    _translate = field_validator("translate")(_check_coordinates)

    @field_validator("scale")
    @classmethod
    def _nonzero_scale(cls, v):
        if any(x == 0.0 for x in _rgb(v)):
            raise ValueError("must be non-zero (a zero scale flattens the mesh)")
        if any(abs(x) > C.MAX_COORDINATE for x in _rgb(v)):
            raise ValueError(f"must lie within +-{C.MAX_COORDINATE:g}")
        return v

    def apply(self, vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return meshes.transform_vertices(vertices, faces, _rgb(self.scale), self.rotate, self.translate)


def _max_triangles() -> int:
    return meshes.limit(C.MAX_TRIANGLES, C.MAX_TRIANGLES_ENV)


UV = tuple[float, float]
#: Corner uvs of a triangle without texture coordinates: uv = its barycentrics (b1, b2).
BARYCENTRIC_UVS = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])


class Triangle(_Strict):
    type: Literal["triangle"]
    vertices: tuple[Vec3, Vec3, Vec3]
    material: MaterialRef
    #: Texture coordinates of the three vertices; default: the barycentrics (b1, b2).
    uvs: Optional[tuple[UV, UV, UV]] = None

    def triangle_uvs(self) -> np.ndarray:
        """(1, 3, 2)."""
        return (BARYCENTRIC_UVS if self.uvs is None else np.asarray(self.uvs, float)).reshape(1, 3, 2)

    @field_validator("vertices")
    @classmethod
    def _coordinates(cls, v):
        for p in v:
            _check_coordinates(p)
        return v

    def triangles(self) -> np.ndarray:
        """(1, 3, 3): the vertices."""
        return np.asarray(self.vertices, dtype=np.float64).reshape(1, 3, 3)


class Mesh(_Strict):
    """Inline (vertices + faces) or a file (OBJ or PLY, read by trimesh), optionally transformed.
    The triangles (transform applied) are kept on the validated object: compiling never reads
    a file, and the scene's JSON keeps ``file`` as written."""
    type: Literal["mesh"]
    vertices: Optional[list[Vec3]] = None
    #: 0-based indices into vertices, 3 (a triangle) or 4 (a quad, split into two) per face.
    faces: Optional[list[list[Annotated[int, Field(ge=0)]]]] = None
    #: An .obj or .ply file, relative to the scene file's (or the submission's) folder.
    file: Optional[str] = None
    material: MaterialRef
    transform: Optional[Transform] = None
    #: Texture coordinates, one [u, v] per vertex (inline meshes; files bring their own: OBJ vt
    #: with v flipped, PLY u/v or s/t); default: each triangle's barycentrics.
    uvs: Optional[list[UV]] = None
    _triangles: np.ndarray = PrivateAttr(default_factory=lambda: np.empty((0, 3, 3)))
    _uvs: Optional[np.ndarray] = PrivateAttr(default=None)

    @field_validator("vertices")
    @classmethod
    def _coordinates(cls, v):
        for p in v or ():
            _check_coordinates(p)
        return v

    @model_validator(mode="after")
    def _load(self, info: ValidationInfo) -> "Mesh":
        if self.file is not None:
            if self.vertices is not None or self.faces is not None:
                raise ValueError("file: give either file or vertices and faces, not both")
            base_dir = (info.context or {}).get("base_dir")
            if base_dir is None:
                raise ValueError("file: mesh files are only allowed in scene files, batch "
                                 "submissions and jobs posted with their files (multipart); "
                                 "or use inline vertices/faces")
            if self.uvs is not None:
                raise ValueError("uvs: a mesh file brings its own texture coordinates")
            try:
                vertices, faces, uvs = meshes.load_mesh_file_uv(Path(base_dir), self.file)
            except ValueError as err:
                raise ValueError(f"file: {err}") from None
        else:
            if self.vertices is None or self.faces is None:
                missing = "vertices" if self.vertices is None else "faces"
                raise ValueError(f"{missing}: required field is missing (a mesh needs vertices "
                                 f"and faces, or a file)")
            count = 0
            for i, f in enumerate(self.faces):
                if len(f) not in (3, 4):
                    raise ValueError(f"faces[{i}]: must have 3 or 4 vertex indices (has {len(f)})")
                if max(f) >= len(self.vertices):
                    raise ValueError(f"faces[{i}]: index {max(f)} is out of range "
                                     f"({len(self.vertices)} vertices)")
                count += len(f) - 2
            if count > _max_triangles():
                raise ValueError(f"faces: {count} triangles exceed the limit of {_max_triangles()} "
                                 f"({C.MAX_TRIANGLES_ENV})")
            vertices = np.asarray(self.vertices, dtype=np.float64).reshape(-1, 3)
            faces = meshes.split_faces(self.faces)
            uvs = None
            if self.uvs is not None:
                if len(self.uvs) != len(self.vertices):
                    raise ValueError(f"uvs: must give one [u, v] per vertex ({len(self.vertices)}, "
                                     f"not {len(self.uvs)})")
                uvs = np.asarray(self.uvs, dtype=np.float64).reshape(-1, 2)
        if uvs is not None:
            self._uvs = uvs[faces]  # per corner, before the transform may reverse the winding
        if self.transform is not None:
            flipped = self.transform.apply(vertices, faces)
            vertices, new_faces = flipped
            if self._uvs is not None and not np.array_equal(new_faces, faces):
                self._uvs = self._uvs[:, ::-1]  # a mirroring transform reversed each face
            faces = new_faces
        self._triangles = vertices[faces]
        return self

    def triangle_uvs(self) -> np.ndarray:
        """(m, 3, 2): each triangle's corner uvs (barycentric corners where none are given)."""
        if self._uvs is None:
            return np.broadcast_to(BARYCENTRIC_UVS, (len(self._triangles), 3, 2))
        return self._uvs

    def triangles(self) -> np.ndarray:
        """(m, 3, 3): every triangle's vertices, transform applied (degenerate ones included)."""
        return self._triangles


Object = Annotated[Union[Sphere, Plane, Triangle, Mesh], Field(discriminator="type")]


class Camera(_Strict):
    """Pinhole camera, or a thin lens (Mitsuba's ``thinlens``) when aperture_radius > 0.
    Default: the lecture's (origin, looking down -z, up +y, fov 90, a pinhole)."""
    position: Vec3 = (0.0, 0.0, 0.0)
    look_at: Vec3 = (0.0, 0.0, -1.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    #: Full horizontal field of view in degrees, in (0, 180).
    fov: float = Field(90.0, gt=0.0, lt=180.0)
    #: Radius of the lens's aperture (scene units); 0 is the pinhole (everything sharp).
    aperture_radius: float = Field(0.0, ge=0.0, le=C.MAX_APERTURE)
    #: Distance of the plane in focus along the view direction; default |look_at - position|.
    focus_distance: Optional[float] = Field(None, gt=0.0, le=C.MAX_COORDINATE)
    _position = field_validator("position", "look_at")(_check_coordinates)

    @property
    def focus(self) -> float:
        """The focus distance, the default filled in."""
        if self.focus_distance is not None:
            return self.focus_distance
        return _norm(tuple(a - b for a, b in zip(self.look_at, self.position)))

    @model_validator(mode="after")
    def _basis(self) -> "Camera":
        forward = tuple(a - b for a, b in zip(self.look_at, self.position))
        f = _norm(forward)
        if not f > 0.0:
            raise ValueError("look_at: must differ from position")
        u = _norm(self.up)
        if not u > 0.0:
            raise ValueError("up: must be a non-zero vector")
        cx = forward[1] * self.up[2] - forward[2] * self.up[1]
        cy = forward[2] * self.up[0] - forward[0] * self.up[2]
        cz = forward[0] * self.up[1] - forward[1] * self.up[0]
        if _norm((cx, cy, cz)) / (f * u) < C.MIN_CAMERA_SIN:
            raise ValueError("up: must not be parallel to the view direction (look_at - position)")
        return self


class Environment(_Strict):
    """Radiance arriving from infinitely far away where a ray leaves the scene: a constant
    (Mitsuba's ``constant``) or a latitude-longitude map (Mitsuba's ``envmap``; the mapping is
    tracer.environment's). Seen by camera rays, mirrors and glass; lights every surface."""
    #: Constant radiance from every direction.
    radiance: Optional[Color] = None
    #: A lat-long map (.exr, .hdr linear; .png, .jpg sRGB-decoded), relative to the scene
    #: file's (or the submission's) folder; a scene posted as plain JSON may name a built-in
    #: map (sky.exr).
    file: Optional[str] = None
    #: The map's texels are multiplied by this.
    scale: float = Field(1.0, ge=0.0, le=C.MAX_EMISSION)
    #: Degrees about X, then Y, then Z (as a mesh transform's rotate): the map's frame in the world.
    rotate: Vec3 = (0.0, 0.0, 0.0)
    _texels: np.ndarray = PrivateAttr(default_factory=lambda: np.zeros((1, 1, 3)))

    @field_validator("radiance")
    @classmethod
    def _radiance(cls, c):
        return c if c is None else _check_emission(c)

    @model_validator(mode="after")
    def _load(self, info: ValidationInfo) -> "Environment":
        if (self.radiance is None) == (self.file is None):
            raise ValueError("radiance: give either radiance (a constant sky) or file (a map), "
                             "exactly one")
        if self.radiance is not None:
            if self.scale != 1.0 or any(self.rotate):
                field = "scale" if self.scale != 1.0 else "rotate"
                raise ValueError(f"{field}: applies to a map (file) only")
            self._texels = np.asarray(_rgb(self.radiance), dtype=np.float64).reshape(1, 1, 3)
            return self
        # A scene without a folder (plain JSON posted to the service) may name the built-in maps
        # (those next to the built-in scenes): the submit page's examples post their scene's text.
        base_dir = (info.context or {}).get("base_dir") or BUILTIN_SCENES
        try:
            texels = env_files.load_env_file(Path(base_dir), self.file)
        except ValueError as err:
            raise ValueError(f"file: {err}") from None
        self._texels = texels * self.scale
        return self

    def texels(self) -> np.ndarray:
        """(H, W, 3): linear radiance, scale applied (a constant: one texel)."""
        return self._texels


class Sampler(str, Enum):
    sobol = "sobol"          # Owen-scrambled Sobol', padded by dimension pairs (kernels/sobol.py)
    random = "random"        # pseudo-random, a hash of (seed, pixel, sample, dimension)
    halton = "halton"        # Halton, a prime base per dimension, randomised per pixel
    painterly = "painterly"  # the lecture's correlated Halton, for its look (biased)


class DiffuseSampling(str, Enum):
    cosine = "cosine"    # pdf cos/pi: weight = albedo
    uniform = "uniform"  # the lecture's: pdf 1/(2 pi), weight = 2 albedo cos


class RouletteMode(str, Enum):
    throughput = "throughput"  # survive with probability max(throughput), capped at 1 (pbrt-v4)
    fixed = "fixed"            # the lecture's: stop with a fixed probability


class Integrator(str, Enum):
    path = "path"  # the lecture's: paths find lights only by hitting them
    nee = "nee"    # next-event estimation of emissive spheres, combined by MIS


class RussianRoulette(_Strict):
    #: Roulette starts once a path has this many segments (the lecture's and Mitsuba's 5).
    start_depth: int = Field(5, ge=1)
    mode: RouletteMode = RouletteMode.throughput
    #: Stop probability of the fixed mode (the lecture's 0.1).
    stop_probability: float = Field(0.1, gt=0.0, lt=1.0)


class Render(_Strict):
    width: int = Field(256, ge=1)
    height: int = Field(256, ge=1)
    spp: int = Field(64, ge=1)
    seed: int = Field(0, ge=0, lt=2**63)
    sampler: Sampler = Sampler.sobol
    diffuse_sampling: DiffuseSampling = DiffuseSampling.cosine
    russian_roulette: RussianRoulette = RussianRoulette()
    #: Most segments one path may have.
    max_depth: int = Field(C.DEFAULT_MAX_DEPTH, ge=1)
    integrator: Integrator = Integrator.nee

    @property
    def independent_samples(self) -> bool:
        """Are a pixel's samples independent (pseudo-random)? Then the film estimates its error
        from the second moment; the QMC samplers' samples are correlated within a pixel, so it
        uses the two independently randomised halves instead (tracer.film.Film.variance_of_mean)."""
        return self.sampler == Sampler.random


class Scene(_Strict):
    name: str = "scene"
    description: str = ""
    camera: Camera = Camera()
    materials: dict[str, Material] = {}
    objects: list[Object] = []
    #: Radiance from where rays leave the scene; None: black (nothing comes from outside).
    environment: Optional[Environment] = None
    render: Render = Render()

    @model_validator(mode="after")
    def _material_names(self) -> "Scene":
        for i, obj in enumerate(self.objects):
            if isinstance(obj.material, str) and obj.material not in self.materials:
                known = ", ".join(sorted(self.materials)) or "none"
                raise ValueError(f"objects[{i}].material: unknown material {obj.material!r} "
                                 f"(defined: {known})")
        texels = 0
        for m in self.materials.values():
            for value in (getattr(m, "albedo", None), getattr(m, "specular_reflectance", None)):
                if isinstance(value, ImageTexture):
                    texels += value.texels().shape[0] * value.texels().shape[1]
        for o in self.objects:
            if not isinstance(o.material, str):
                for value in (getattr(o.material, "albedo", None),
                              getattr(o.material, "specular_reflectance", None)):
                    if isinstance(value, ImageTexture):
                        texels += value.texels().shape[0] * value.texels().shape[1]
        from .textures import max_texels
        if texels > max_texels():
            raise ValueError(f"materials: {texels} image texels exceed the limit of {max_texels()} "
                             f"per scene ({C.MAX_TEXELS_ENV}; 12 bytes each)")
        total = sum(len(o.triangles()) for o in self.objects if isinstance(o, (Triangle, Mesh)))
        if total > _max_triangles():
            raise ValueError(f"objects: {total} triangles exceed the limit of {_max_triangles()} per "
                             f"scene ({C.MAX_TRIANGLES_ENV})")
        return self

    def material_of(self, obj) -> Diffuse | Mirror | Glass | Conductor:
        return self.materials[obj.material] if isinstance(obj.material, str) else obj.material


_HIDDEN_LOC = ("sphere", "plane", "triangle", "mesh", "diffuse", "mirror", "glass", "conductor", "name",
               "inline", "texture", "color", "checkerboard", "image")


def error_path(loc: tuple) -> str:
    """A pydantic error location as the user's field path: objects[3].material.ior."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in _HIDDEN_LOC or part.startswith(("tagged-union[", "function-")):
            continue  # union tags and validator names are not part of the user's path
        else:
            out += ("." if out else "") + part
    return out


_RULES = {
    "greater_than": "must be > {gt}",
    "greater_than_equal": "must be >= {ge}",
    "less_than": "must be < {lt}",
    "less_than_equal": "must be <= {le}",
    "finite_number": "must be a finite number (NaN and Infinity are not allowed)",
    "extra_forbidden": "unknown field (not part of the scene format)",
    "missing": "required field is missing",
}
#: Model-level rules name their own field at the start of the message.
_SELF_NAMED = re.compile(r"^((?:objects\[\d+\]\.)?[a-z_]+(?:\[\d+\])*): (.*)$", re.S)


def format_errors(err: ValidationError) -> list[str]:
    """One ``"path: rule"`` line per pydantic error."""
    lines = []
    for e in err.errors():
        rule = _RULES.get(e["type"])
        msg = rule.format(**e.get("ctx", {})) if rule else e["msg"].removeprefix("Value error, ")
        path = error_path(e["loc"])
        if e["type"] == "union_tag_invalid":
            # pydantic's "Input tag 'cube' found using 'type' does not match ...": say it as a rule
            # of the field the user wrote.
            ctx = e.get("ctx", {})
            field = str(ctx.get("discriminator", "type")).strip("'")
            path = ".".join(filter(None, (path, field)))
            msg = f"unknown {field} {ctx.get('tag')!r} (expected one of {ctx.get('expected_tags')})"
        named = _SELF_NAMED.match(msg) if e["type"] == "value_error" else None
        if named:
            head, msg = named.groups()
            path = head if head.startswith("objects") else ".".join(filter(None, (path, head)))
        lines.append(f"{path or '(scene)'}: {msg}")
    return lines


def parse_scene(data: dict | str | bytes, base_dir: Path | None = None) -> Scene:
    """Validate a scene given as a dict or JSON text. Raises SceneError naming each bad field.

    base_dir is the folder a mesh's relative ``file`` resolves in (the scene file's, or a batch
    submission's); None (plain JSON posted to the service) allows inline meshes only."""
    context = {"base_dir": base_dir}
    try:
        if isinstance(data, (str, bytes)):
            return Scene.model_validate_json(data, context=context)
        return Scene.model_validate(data, context=context)
    except ValidationError as err:
        raise SceneError(format_errors(err)) from None


def scene_path(source: str | Path | None = None) -> Path:
    """The file a scene source names: a path, or a built-in name; None: the built-in room.
    Its folder is where the scene's mesh files resolve (base_dir of parse_scene)."""
    if source is None:
        source = DEFAULT_SCENE
    path = Path(source)
    if not path.exists() and (BUILTIN_SCENES / path.name).exists():
        path = BUILTIN_SCENES / path.name
    return path


def load_scene(source: str | Path | None = None) -> Scene:
    """Load a scene from a file path or a built-in name; None gives the built-in room. Mesh
    files resolve in the scene file's folder."""
    if source is None:
        source = DEFAULT_SCENE
    path = scene_path(source)
    try:
        text = path.read_text()
    except OSError as err:
        raise SceneError([f"(file): cannot read {source}: {err.strerror}"]) from None
    try:
        json.loads(text)
    except json.JSONDecodeError as err:
        raise SceneError([f"(file): not valid JSON at line {err.lineno} column {err.colno}: {err.msg}"]) \
            from None
    return parse_scene(text, base_dir=path.resolve().parent)


def inline_meshes(scene: Scene) -> dict:
    """The scene as JSON with every mesh file replaced by its triangles inline (transform
    applied): what may be posted to the service, which accepts inline meshes only."""
    data = scene.model_dump(mode="json", exclude_none=True)
    for i, obj in enumerate(scene.objects):
        if isinstance(obj, Mesh) and obj.file is not None:
            tris = obj.triangles()
            data["objects"][i] = {"type": "mesh", "material": data["objects"][i]["material"],
                                  "vertices": tris.reshape(-1, 3).tolist(),
                                  "faces": np.arange(3 * len(tris)).reshape(-1, 3).tolist()}
    return data


def builtin_scenes() -> list[str]:
    return sorted(p.name for p in BUILTIN_SCENES.glob("*.json"))
