"""An assignment file: a batch's budget, its reference and its weighted tests (TOML or JSON).

    name = "A3: a room with glass"
    leaderboard = true
    [budget]
    spp = 64
    size = "128x128"
    time_limit_s = 30
    [reference]
    scene = "reference.json"        # or file = "reference.exr", job = "<job id>",
                                    # or own_scene = true (each submission's own scene)
    [[tests]]
    name = "matches the reference"
    points = 6
    visibility = "after_due_date"
    rule = { kind = "matches_reference", metric = "flip", full_at = 0.05, zero_at = 0.2 }

Rules (``kind``): ``valid_scene``, ``no_invalid_samples``, ``within_budget``,
``matches_reference`` (FLIP / relMSE / PSNR: full credit at or better than ``full_at``, none at or
worse than ``zero_at``, linear between), ``unbiased`` (a student's own render against the
reference of its scene, service/course/bias.py) and ``feature`` (the scene has at least / fewer
than N of a feature; the features are read from the scene model, see scene_features).

Today's batch flags are the shorthand of an assignment (shorthand()): "scene is valid",
"renders without invalid samples" and, with a reference, "matches the reference" (one point at
FLIP <= --pass-flip, or 0 points with the figures when no threshold is given).
"""
from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

#: Gradescope's visibility values (docs/specs.md of gradescope/autograder_samples).
Visibility = Literal["visible", "hidden", "after_due_date", "after_published"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class ValidScene(_Strict):
    kind: Literal["valid_scene"]


class NoInvalidSamples(_Strict):
    kind: Literal["no_invalid_samples"]


class WithinBudget(_Strict):
    """Rendered to its spp within its budget (a stop at the time limit or at the budget of
    core-seconds fails)."""
    kind: Literal["within_budget"]


class MatchesReference(_Strict):
    kind: Literal["matches_reference"]
    metric: Literal["flip", "relmse", "psnr"] = "flip"
    #: Full credit at or better than this (lower is better for flip/relmse, higher for psnr).
    full_at: float
    #: No credit at or worse than this; linear between. Equal to full_at: pass/fail.
    zero_at: float

    @model_validator(mode="after")
    def _order(self):
        worse = self.zero_at >= self.full_at if self.metric != "psnr" else self.zero_at <= self.full_at
        if not worse:
            side = "above" if self.metric != "psnr" else "below"
            raise ValueError(f"zero_at: must be {side} or equal to full_at for {self.metric} "
                             f"({'higher' if self.metric != 'psnr' else 'lower'} is worse)")
        return self


class Unbiased(_Strict):
    """The student's own render is the reference's expected value plus noise (bias.py)."""
    kind: Literal["unbiased"]


class Feature(_Strict):
    kind: Literal["feature"]
    feature: str = Field(description="a feature of scene_features(): an object or material type "
                                     "(sphere, mesh, glass, ...), emitter, texture, rough, objects, "
                                     "triangles")
    at_least: int | None = Field(None, ge=0)
    below: int | None = Field(None, ge=1)

    @model_validator(mode="after")
    def _known(self):
        known = feature_names()
        if self.feature not in known:
            raise ValueError(f"feature: unknown feature {self.feature!r} (known: "
                             f"{', '.join(sorted(known))})")
        if self.at_least is None and self.below is None:
            self.at_least = 1
        return self


Rule = Annotated[Union[ValidScene, NoInvalidSamples, WithinBudget, MatchesReference, Unbiased,
                       Feature], Field(discriminator="kind")]


class TestSpec(_Strict):
    name: str = Field(min_length=1, max_length=200)
    points: float = Field(1.0, ge=0)
    visibility: Visibility = "visible"
    rule: Rule


class Budget(_Strict):
    spp: int | None = Field(None, ge=1)
    size: str | None = Field(None, pattern=r"^[1-9][0-9]{0,5}x[1-9][0-9]{0,5}$")
    time_limit_s: float | None = Field(None, gt=0, description="each submission's budget of "
                                       "core-seconds (the CPU time of its own tiles)")
    target_error: float | None = Field(None, gt=0)


class ReferenceSpec(_Strict):
    """One of: an image file, a scene rendered once, a finished job, or each submission's own
    scene (for students who hand in their own render)."""
    file: str | None = None
    scene: str | dict | None = None
    job: str | None = Field(None, max_length=64)
    own_scene: bool = False

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("file", "scene", "job") if getattr(self, k) is not None]
        given += ["own_scene"] if self.own_scene else []
        if len(given) != 1:
            raise ValueError(f"give exactly one of file, scene, job, own_scene "
                             f"(got {', '.join(given) or 'none'})")
        return self


class Assignment(_Strict):
    name: str | None = Field(None, max_length=200)
    budget: Budget = Budget()
    reference: ReferenceSpec | None = None
    tests: list[TestSpec] = Field(min_length=1)
    #: Gradescope leaderboard entries (render time, FLIP against the reference).
    leaderboard: bool = False
    seed: int = Field(0, ge=0, lt=2**63)

    @model_validator(mode="after")
    def _consistent(self):
        names = [t.name for t in self.tests]
        for i, t in enumerate(self.tests):
            if names.index(t.name) != i:
                raise ValueError(f"tests[{i}].name: {t.name!r} is used twice")
            needs = {"matches_reference": "reference", "unbiased": "reference"}.get(t.rule.kind)
            if needs and self.reference is None:
                raise ValueError(f"tests[{i}].rule: {t.rule.kind} needs a [reference]")
            if t.rule.kind == "unbiased" and not (self.reference and self.reference.own_scene):
                raise ValueError(f"tests[{i}].rule: unbiased grades a student's own render: "
                                 f"it needs reference.own_scene = true")
        return self

    @property
    def max_score(self) -> float:
        return sum(t.points for t in self.tests)


class AssignmentError(ValueError):
    """An assignment that cannot be used: ``errors`` holds "field.path: rule" lines."""

    def __init__(self, errors: list[str]):
        self.errors = errors
        super().__init__("; ".join(errors))


def _path(loc) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif str(part) in ("valid_scene", "no_invalid_samples", "within_budget",
                           "matches_reference", "unbiased", "feature") or \
                str(part).startswith(("function-", "tagged-union")):
            continue
        else:
            out += ("." if out else "") + str(part)
    return out or "(assignment)"


def validation_errors(err: ValidationError) -> list[str]:
    lines = []
    for e in err.errors():
        msg = e["msg"].removeprefix("Value error, ")
        path = _path(e["loc"])
        if e["type"] == "extra_forbidden":
            msg = "unknown field (not part of the assignment format)"
        elif e["type"] == "missing":
            msg = "required field is missing"
        # A model-level rule names its own field first: tests[2].rule: ... -> one path.
        head, _, rest = msg.partition(": ")
        if rest and " " not in head:
            path, msg = (head if path == "(assignment)" else f"{path}.{head}"), rest
        lines.append(f"{path}: {msg}")
    return lines


def parse_assignment(data: dict | str | bytes) -> Assignment:
    """Validated in strict mode, as a batch's options are: false is not a seed, "8" not an spp
    (the published schema says so, and every client generated from it)."""
    try:
        if isinstance(data, (str, bytes)):
            data = json.loads(data)
        return Assignment.model_validate(data, strict=True)
    except json.JSONDecodeError as err:
        raise AssignmentError([f"(assignment): not valid JSON (line {err.lineno} column "
                               f"{err.colno}: {err.msg})"]) from None
    except ValidationError as err:
        raise AssignmentError(validation_errors(err)) from None


def load_assignment(path: str | Path) -> tuple[Assignment, Path]:
    """An assignment file (.toml, else JSON) and the folder its paths resolve in."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise AssignmentError([f"(assignment): cannot read {path} ({err.strerror})"]) from None
    if path.suffix.lower() == ".toml":
        import tomllib
        try:
            data = tomllib.loads(raw.decode("utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
            raise AssignmentError([f"(assignment): not valid TOML ({err})"]) from None
        return parse_assignment(data), path.parent
    return parse_assignment(raw), path.parent


def shorthand(*, with_reference: bool, pass_flip: float | None) -> Assignment:
    """Today's flags as a one-test-per-check assignment (the historical three tests)."""
    tests = [TestSpec(name="scene is valid", rule=ValidScene(kind="valid_scene")),
             TestSpec(name="renders without invalid samples",
                      rule=NoInvalidSamples(kind="no_invalid_samples"))]
    reference = None
    if with_reference:
        # Where the flags' reference comes from is the batch's business (--reference,
        # --reference-scene, reference_job); the placeholder only satisfies the rule that a
        # matches_reference test has a reference.
        reference = ReferenceSpec(job="(flags)")
        threshold = pass_flip if pass_flip is not None else 1.0
        tests.append(TestSpec(name="matches the reference", points=1.0 if pass_flip is not None
                              else 0.0, rule=MatchesReference(kind="matches_reference",
                                                              metric="flip", full_at=threshold,
                                                              zero_at=threshold)))
    return Assignment(tests=tests, reference=reference)


# --- scene features, read from the scene model itself ------------------------------------------

@lru_cache(maxsize=1)
def feature_names() -> frozenset[str]:
    """Every feature a rule may name: each ``type`` tag the scene schema can state (so a new
    shape, material or texture type is a feature as soon as the scene format has it), plus the
    counts and the umbrella features scene_features derives."""
    from tracer.scene import Scene
    names = set()

    def walk(node):
        if isinstance(node, dict):
            t = node.get("properties", {}).get("type", {})
            for key in ("const",):
                if key in t:
                    names.add(t[key])
            for v in t.get("enum", []) if isinstance(t.get("enum"), list) else []:
                names.add(v)
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)
    walk(Scene.model_json_schema())
    return frozenset(names | {"emitter", "texture", "rough", "objects", "triangles"})


def scene_features(scene) -> dict[str, int]:
    """Counts of what a (validated) scene uses: every ``type`` tag found in its objects and the
    materials they use, ``emitter`` (objects with a material that emits), ``texture`` (typed
    values nested in a material), ``rough`` (materials with a roughness above 0), ``objects``
    and ``triangles``. Generic: it walks the scene model's data, so it needs no change when the
    scene format gains a type."""
    counts: dict[str, int] = {}

    def add(name, k=1):
        counts[name] = counts.get(name, 0) + k

    def walk(node, in_material: bool, top: bool):
        if isinstance(node, dict):
            if "type" in node and isinstance(node["type"], str):
                add(node["type"])
                if in_material and not top:
                    add("texture")
            if in_material and isinstance(node.get("roughness"), (int, float)) and node["roughness"] > 0:
                add("rough")
            for key, value in node.items():
                if key != "type":
                    walk(value, in_material, False)
        elif isinstance(node, list):
            for v in node:
                walk(v, in_material, False)

    triangles = 0
    for obj in scene.objects:
        data = obj.model_dump(mode="json", exclude={"material"})
        walk(data, False, True)
        material = scene.material_of(obj).model_dump(mode="json")
        walk(material, True, True)
        emission = material.get("emission", 0)
        if any(v > 0 for v in (emission if isinstance(emission, list) else [emission])):
            add("emitter")
        if hasattr(obj, "triangles"):
            triangles += len(obj.triangles())
    counts["objects"] = len(scene.objects)
    counts["triangles"] = triangles
    return counts


def json_schema() -> dict:
    """The assignment format's JSON Schema (published as docs/assignment.schema.json)."""
    schema = Assignment.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "paintfarm assignment"
    return schema


if __name__ == "__main__":   # python -m service.course.assignment > docs/assignment.schema.json
    print(json.dumps(json_schema(), indent=2))
