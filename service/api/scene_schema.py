"""The scene format's JSON Schema, for the OpenAPI document, GET /scene.schema.json and the file
docs/scene.schema.json that students point their editors at.

It is generated from the tracer's pydantic models, so it cannot drift from what the tracer
accepts. Pydantic writes types, defaults and the Field ranges; this module adds what pydantic
cannot see: the descriptions the tracer keeps as `#:` comments above a field and `# ...` comments
after an enum member, the ranges its validators enforce (albedo in [0, 1], emission and
coordinates bounded), the service's limits (spp, objects, pixels), and a description for each
field that has no comment in the tracer.

Rules JSON Schema cannot state (a material name must be defined in `materials`, the camera's `up`
must not be parallel to the view, a plane's normal must be non-zero, width x height <= the pixel
limit) are written into the descriptions; the service still checks them and answers 422.

    python -m service.api.scene_schema > docs/scene.schema.json   # regenerate the shipped file
"""
from __future__ import annotations

import copy
import inspect
import json
import re
import sys
from enum import Enum
from functools import lru_cache
from pathlib import Path

from pydantic import ValidationError

from tracer import SceneError
from tracer import constants as C
from tracer import scene as scene_module
from tracer.scene import Scene, format_errors

from service.config import Settings

SCHEMA_ID = "https://paintfarm.invalid/scene.schema.json"
SHIPPED_FILE = Path(__file__).resolve().parents[2] / "docs" / "scene.schema.json"

#: Descriptions for fields the tracer does not comment, keyed "Model.field".
FIELD_NOTES = {
    "Checkerboard.texture": "texture kind",
    "Checkerboard.color0": "colour where the two masks agree (Mitsuba 3.9.1), each in [0, 1]",
    "Checkerboard.color1": "colour elsewhere, each in [0, 1]",
    "Conductor.type": "material kind",
    "Conductor.eta": "real part of the complex index of refraction, per channel (or a preset)",
    "Conductor.k": "imaginary part (extinction) of the complex index of refraction, per channel",
    "Conductor.specular_reflectance": "reflectance multiplying the Fresnel term: a colour in [0, 1] or a texture",
    "ImageTexture.texture": "texture kind",
    "ImageTexture.file": "image file, relative to the scene's folder (the mesh files' rules)",
    "ImageTexture.scale": "(u', v') = scale * (u, v): one factor or [su, sv]",
    "ImageTexture.filter": "bilinear or nearest texel lookup",
    "ImageTexture.wrap": "what happens outside [0, 1]: repeat, clamp or mirror",
    "ImageTexture.raw": "true: 8- and 16-bit texels are used as they are, not sRGB-decoded",
    "Scene.name": "shown in job lists and image titles",
    "Scene.description": "free text, ignored by the renderer",
    "Scene.camera": "the pinhole camera",
    "Scene.materials": "named materials that objects may refer to by name",
    "Scene.objects": "the shapes of the scene",
    "Scene.render": "image size, samples and the light transport algorithm",
    "Camera.position": "eye position",
    "Camera.look_at": "the point the camera looks at (must differ from position)",
    "Camera.up": "up direction: non-zero, not parallel to look_at - position",
    "Sphere.center": "centre of the sphere",
    "Sphere.radius": "radius, > 0",
    "Sphere.material": "a name from `materials` (it must be defined there) or an inline material",
    "Plane.point": "any point on the plane",
    "Plane.normal": "the plane's normal: a non-zero vector (its length does not matter)",
    "Plane.material": "a name from `materials` (it must be defined there) or an inline material",
    "Diffuse.albedo": "reflectance: one number for grey or [r, g, b], each in [0, 1]",
    "Mirror.albedo": "reflectance tint: one number for grey or [r, g, b], each in [0, 1]",
    "Glass.ior": "index of refraction",
    "Glass.fresnel": "exact dielectric Fresnel or Schlick's approximation",
    "Render.width": "image width in pixels (width x height is limited by the service)",
    "Render.height": "image height in pixels",
    "Render.spp": "samples per pixel to render",
    "Render.seed": "random seed: the same seed gives the same image, bit for bit",
    "Render.sampler": "sample sequence",
    "Render.diffuse_sampling": "how diffuse bounces pick a direction",
    "Render.russian_roulette": "how paths are ended early without bias",
    "Render.integrator": "light transport algorithm",
    "RussianRoulette.mode": "throughput-based or the lecture's fixed probability",
    "Diffuse.type": "material kind", "Mirror.type": "material kind", "Glass.type": "material kind",
    "Sphere.type": "object kind", "Plane.type": "object kind",
    "Triangle.type": "object kind", "Mesh.type": "object kind",
    "Triangle.vertices": "the three corners [[x, y, z], [x, y, z], [x, y, z]]",
    "Triangle.material": "a name from `materials` (it must be defined there) or an inline material",
    "Mesh.vertices": "vertex positions [[x, y, z], ...] (with faces; or give file instead)",
    "Mesh.material": "a name from `materials` (it must be defined there) or an inline material",
    "Mesh.transform": "scale, then rotate, then translate the mesh's vertices",
    "Transform.translate": "offset [tx, ty, tz] added last",
}
_COMMENT = re.compile(r"^\s*#:\s?(.*)$")
_FIELD = re.compile(r"^\s*([a-z_][a-z0-9_]*)\s*:")
_MEMBER = re.compile(r'^\s*([a-z_][a-z0-9_]*)\s*=\s*"[^"]*"\s*#\s*(.*)$')


def _source_notes() -> dict[str, str]:
    """`#:` comments above fields ("Model.field") and trailing comments of enum members
    ("Enum.member"), read from the tracer's scene module."""
    notes: dict[str, str] = {}
    for name, cls in vars(scene_module).items():
        if not isinstance(cls, type) or cls.__module__ != scene_module.__name__:
            continue
        try:
            lines = inspect.getsource(cls).splitlines()
        except (OSError, TypeError):
            continue
        pending: list[str] = []
        for line in lines[1:]:
            if m := _COMMENT.match(line):
                pending.append(m.group(1))
                continue
            if issubclass(cls, Enum) and (m := _MEMBER.match(line)):
                notes[f"{name}.{m.group(1)}"] = m.group(2)
            elif pending and (m := _FIELD.match(line)):
                notes[f"{name}.{m.group(1)}"] = " ".join(pending)
            pending = []
    # A field declared on a base class (the materials' emission) is documented on each subclass.
    for name, cls in vars(scene_module).items():
        if isinstance(cls, type) and hasattr(cls, "model_fields"):
            for base in cls.__mro__[1:]:
                for key, text in list(notes.items()):
                    model, _, fld = key.partition(".")
                    if model == base.__name__ and fld in cls.model_fields:
                        notes.setdefault(f"{name}.{fld}", text)
    return notes


def _bound_numbers(node: dict, lo: float | None, hi: float | None) -> None:
    """Put a range on a number, and on the items of a [x, y, z] array, wherever node allows
    (a reflectance is a colour or a texture: the colour's branch of its oneOf)."""
    for outer in node.get("oneOf", [node]):
        if "anyOf" in outer or outer.get("type") in ("number", "array"):
            _bound_branches(outer, lo, hi)


def _bound_branches(node: dict, lo: float | None, hi: float | None) -> None:
    for branch in node.get("anyOf", [node]):
        targets = branch.get("prefixItems", []) if branch.get("type") == "array" else [branch]
        for t in targets:
            if t.get("type") == "number":
                if lo is not None:
                    t["minimum"] = lo
                if hi is not None:
                    t["maximum"] = hi


def _enum_notes(defs: dict, notes: dict[str, str]) -> None:
    for name, d in defs.items():
        if "enum" in d:
            parts = [f"`{v}`: {notes[f'{name}.{v}']}" for v in d["enum"] if f"{name}.{v}" in notes]
            if parts:
                d["description"] = "; ".join(parts)


def scene_json_schema(settings: Settings | None = None, ref_prefix: str = "#/$defs/") -> dict:
    """The scene format as a JSON Schema (draft 2020-12); settings give the service's limits."""
    s = settings or Settings(prewarm=False, workers=1)
    return copy.deepcopy(_scene_json_schema(s.max_spp, s.max_pixels, s.max_objects, ref_prefix))


@lru_cache(maxsize=8)
def _scene_json_schema(max_spp: int, max_pixels: int, max_objects: int, ref_prefix: str) -> dict:
    schema = Scene.model_json_schema(ref_template=ref_prefix + "{model}")
    defs = schema["$defs"]
    defs["Scene"] = {k: v for k, v in schema.items() if k != "$defs"}
    notes = {**_source_notes(), **FIELD_NOTES}
    for name, d in defs.items():
        for fld, prop in d.get("properties", {}).items():
            prop.pop("title", None)
            text = notes.get(f"{name}.{fld}")
            if text and "description" not in prop:
                prop["description"] = text
            if fld in ("albedo", "specular_reflectance", "color0", "color1"):
                _bound_numbers(prop, 0.0, 1.0)
            elif fld == "emission":
                _bound_numbers(prop, 0.0, C.MAX_EMISSION)
            elif fld in ("center", "point", "position", "look_at"):
                _bound_numbers(prop, -C.MAX_COORDINATE, C.MAX_COORDINATE)
    _enum_notes(defs, notes)
    render = defs["Render"]["properties"]
    render["spp"]["maximum"] = max_spp
    render["width"]["maximum"] = render["height"]["maximum"] = max_pixels
    render["width"]["description"] += f" (at most {max_pixels} pixels in all)"
    defs["Scene"]["properties"]["objects"]["maxItems"] = max_objects
    defs["Scene"]["description"] = (
        "A paintfarm scene: what to render. Unknown fields, NaN and Infinity are errors; every "
        "field left out takes the default shown.")
    scene = defs.pop("Scene")
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": SCHEMA_ID,
            "title": "paintfarm scene", **{k: v for k, v in scene.items() if k != "title"},
            "$defs": dict(sorted(defs.items()))}


def openapi_components(settings: Settings) -> dict:
    """The scene's schema as OpenAPI components (Scene plus its parts), refs rewritten."""
    schema = scene_json_schema(settings, ref_prefix="#/components/schemas/")
    defs = schema.pop("$defs")
    for key in ("$schema", "$id"):
        schema.pop(key)
    return {"Scene": schema, **defs}


def parse_request_scene(data: dict, base_dir: Path | None = None) -> Scene:
    """A scene from a request, held to its schema's types: pydantic's lax mode would take
    "64" or true for an integer, which the schema (and so every client generated from it)
    rejects. Validated as JSON in strict mode, where enum names and [x, y, z] arrays are
    still what they are in a file. base_dir: where the files of a scene posted with its files
    are (None: a scene posted as JSON, which may bring none)."""
    try:  # NaN and Infinity pass through json.dumps so that the tracer names their field
        return Scene.model_validate_json(json.dumps(data), strict=True,
                                         context={"base_dir": base_dir})
    except ValidationError as err:
        raise SceneError(format_errors(err)) from None


def render_file(settings: Settings | None = None) -> str:
    return json.dumps(scene_json_schema(settings), indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":
    sys.stdout.write(render_file())
