"""The scene format: a typed, validated description of what to render (the user-facing contract).

A scene is JSON. Unknown keys are errors, NaN and Infinity are errors, and every error names the
field path and the rule, e.g. ``objects[3].radius: must be > 0``. Whatever a scene leaves out
gets the default documented on its field here (and in the README).
"""
from __future__ import annotations

import json
import math
import re
from enum import Enum
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import (BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationError, field_validator,
                      model_validator)

from . import constants as C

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


class _Material(_Strict):
    #: Radiance emitted from both sides of the surface. Default 0 (not a light).
    emission: Color = 0.0
    _emission = field_validator("emission")(_check_emission)


class Diffuse(_Material):
    """Lambertian reflector: BRDF albedo/pi."""
    type: Literal["diffuse"]
    albedo: Color = 0.5
    _albedo = field_validator("albedo")(_check_albedo)


class Mirror(_Material):
    """Perfect specular reflector, tinted by albedo."""
    type: Literal["mirror"]
    albedo: Color = 1.0
    _albedo = field_validator("albedo")(_check_albedo)


class Fresnel(str, Enum):
    exact = "exact"
    schlick = "schlick"


class Glass(_Material):
    """Smooth dielectric: Snell refraction, Fresnel reflection, total internal reflection."""
    type: Literal["glass"]
    ior: float = Field(1.5, gt=0.0, le=C.MAX_IOR)
    fresnel: Fresnel = Fresnel.exact


Material = Annotated[Union[Diffuse, Mirror, Glass], Field(discriminator="type")]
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
    _point = field_validator("point")(_check_coordinates)

    @field_validator("normal")
    @classmethod
    def _nonzero(cls, v: Vec3) -> Vec3:
        n = _norm(v)
        if not (n > 0.0 and math.isfinite(n)):
            raise ValueError("must be a non-zero, finite vector")
        return v


Object = Annotated[Union[Sphere, Plane], Field(discriminator="type")]


class Camera(_Strict):
    """Pinhole camera. Default: the lecture's (origin, looking down -z, up +y, fov 90)."""
    position: Vec3 = (0.0, 0.0, 0.0)
    look_at: Vec3 = (0.0, 0.0, -1.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    #: Full horizontal field of view in degrees, in (0, 180).
    fov: float = Field(90.0, gt=0.0, lt=180.0)
    _position = field_validator("position", "look_at")(_check_coordinates)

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


class Scene(_Strict):
    name: str = "scene"
    description: str = ""
    camera: Camera = Camera()
    materials: dict[str, Material] = {}
    objects: list[Object] = []
    render: Render = Render()

    @model_validator(mode="after")
    def _material_names(self) -> "Scene":
        for i, obj in enumerate(self.objects):
            if isinstance(obj.material, str) and obj.material not in self.materials:
                known = ", ".join(sorted(self.materials)) or "none"
                raise ValueError(f"objects[{i}].material: unknown material {obj.material!r} "
                                 f"(defined: {known})")
        return self

    def material_of(self, obj: Sphere | Plane) -> Diffuse | Mirror | Glass:
        return self.materials[obj.material] if isinstance(obj.material, str) else obj.material


_HIDDEN_LOC = ("sphere", "plane", "diffuse", "mirror", "glass", "name", "inline")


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
_SELF_NAMED = re.compile(r"^((?:objects\[\d+\]\.)?[a-z_]+): (.*)$", re.S)


def format_errors(err: ValidationError) -> list[str]:
    """One ``"path: rule"`` line per pydantic error."""
    lines = []
    for e in err.errors():
        rule = _RULES.get(e["type"])
        msg = rule.format(**e.get("ctx", {})) if rule else e["msg"].removeprefix("Value error, ")
        path = error_path(e["loc"])
        named = _SELF_NAMED.match(msg) if e["type"] == "value_error" else None
        if named:
            head, msg = named.groups()
            path = head if head.startswith("objects") else ".".join(filter(None, (path, head)))
        lines.append(f"{path or '(scene)'}: {msg}")
    return lines


def parse_scene(data: dict | str | bytes) -> Scene:
    """Validate a scene given as a dict or JSON text. Raises SceneError naming each bad field."""
    try:
        if isinstance(data, (str, bytes)):
            return Scene.model_validate_json(data)
        return Scene.model_validate(data)
    except ValidationError as err:
        raise SceneError(format_errors(err)) from None


def load_scene(source: str | Path | None = None) -> Scene:
    """Load a scene from a file path or a built-in name; None gives the built-in room."""
    if source is None:
        source = DEFAULT_SCENE
    path = Path(source)
    if not path.exists() and (BUILTIN_SCENES / path.name).exists():
        path = BUILTIN_SCENES / path.name
    try:
        text = path.read_text()
    except OSError as err:
        raise SceneError([f"(file): cannot read {source}: {err.strerror}"]) from None
    try:
        json.loads(text)
    except json.JSONDecodeError as err:
        raise SceneError([f"(file): not valid JSON at line {err.lineno} column {err.colno}: {err.msg}"]) \
            from None
    return parse_scene(text)


def builtin_scenes() -> list[str]:
    return sorted(p.name for p in BUILTIN_SCENES.glob("*.json"))
