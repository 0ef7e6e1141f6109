"""Integrity hints: submissions that are copies or near copies of each other or of the example
scenes, and renders that match each other too closely. Hints for the staff to look at, never a
verdict: two students may well start from the same example scene.

- Copies: a canonical form of the scene as rendered, where key order, whitespace, the names of
  materials (each object's material is replaced by the material itself), the order of objects
  and the render settings (budget, seed) do not count. Equal canonical forms: a copy.
- Near copies: the same objects of the same types whose numbers agree once rounded to
  INTEGRITY_ROUND_DIGITS decimals (a scene nudged by a few hundredths).
- Renders: two images whose relMSE against each other is below INTEGRITY_RENDER_RELMSE. Two
  independent renders of one scene differ by their noise; a student's render copied from
  another's does not.
The example scenes are paintfarm's built-in scenes (tracer/scenes) and any given.
"""
from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path

import numpy as np

from service.config import INTEGRITY_RENDER_RELMSE, INTEGRITY_ROUND_DIGITS


def canonical(scene: dict) -> list:
    """The scene's objects with their materials inlined, each as sorted-key JSON, sorted; the
    camera first. Material names, key order, object order and render settings drop out."""
    materials = scene.get("materials") or {}
    objects = []
    for obj in scene.get("objects") or []:
        obj = dict(obj)
        m = obj.get("material")
        obj["material"] = materials.get(m, m) if isinstance(m, str) else m
        objects.append(json.dumps(obj, sort_keys=True, separators=(",", ":")))
    camera = json.dumps(scene.get("camera") or {}, sort_keys=True, separators=(",", ":"))
    return [camera, *sorted(objects)]


def _rounded(node, digits: int):
    if isinstance(node, float):
        return round(node, digits)
    if isinstance(node, list):
        return [_rounded(v, digits) for v in node]
    if isinstance(node, dict):
        return {k: _rounded(v, digits) for k, v in node.items()}
    return node


def _key(parts: list) -> str:
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def near_key(scene: dict, digits: int = INTEGRITY_ROUND_DIGITS) -> str:
    return _key(canonical(_rounded(scene, digits)))


def example_scenes(extra: list[Path] = ()) -> dict[str, dict]:
    from tracer.scene import BUILTIN_SCENES, load_scene
    out = {}
    for path in [*sorted(Path(BUILTIN_SCENES).glob("*.json")), *extra]:
        try:
            out[f"example {path.stem}"] = load_scene(path).model_dump(mode="json")
        except Exception:
            continue
    return out


def _keys(scenes: dict[str, dict]) -> list[tuple[str, str, str]]:
    """(who, exact key, near key) of each scene."""
    return [(who, _key(canonical(scene)), near_key(scene)) for who, scene in scenes.items()]


@functools.lru_cache(maxsize=1)
def _builtin_keys() -> tuple[tuple[str, str, str], ...]:
    """The built-in scenes' keys, once per process: they ship with the package, and a batch's
    report (these hints with it) is written again after every submission that finishes, and
    reading and validating every built-in scene cost each write 0.3-0.7 s of CPU."""
    return tuple(_keys(example_scenes()))


def find(scenes: dict[str, dict], images: dict[str, np.ndarray | None],
         examples: dict[str, dict] | None = None) -> dict[str, list[str]]:
    """Per student, the hints about them (student -> lines). examples: the example scenes
    (name -> scene; default: the built-in ones)."""
    hints: dict[str, list[str]] = {s: [] for s in set(scenes) | set(images)}
    example_keys = _builtin_keys() if examples is None else _keys(examples)
    exact, near = {}, {}
    for who, exact_key, near_key_ in [*example_keys, *_keys(scenes)]:
        exact.setdefault(exact_key, []).append(who)
        near.setdefault(near_key_, []).append(who)
    for groups, what in ((exact, "the same scene as"), (near, "a near copy of")):
        for members in groups.values():
            students = [m for m in members if m in scenes]
            for s in students:
                others = [m for m in members if m != s]
                if what == "a near copy of":  # an exact copy is said once, as such
                    same = next(g for g in exact.values() if s in g)
                    others = [m for m in others if m not in same]
                if others:
                    hints[s].append(f"{what} {', '.join(sorted(others))} (material names, key "
                                    f"order, object order and render settings ignored"
                                    + (f"; numbers rounded to {INTEGRITY_ROUND_DIGITS} decimals)"
                                       if what == "a near copy of" else ")"))
    students = sorted(s for s, im in images.items() if im is not None)
    for i, a in enumerate(students):
        for b in students[i + 1:]:
            ia, ib = images[a], images[b]
            if ia.shape != ib.shape:
                continue
            d = float(np.mean((ia - ib) ** 2 / (ib ** 2 + 0.01)))
            if d < INTEGRITY_RENDER_RELMSE:
                hints[a].append(f"render matches {b}'s (relMSE {d:.2g}): closer than noise allows")
                hints[b].append(f"render matches {a}'s (relMSE {d:.2g}): closer than noise allows")
    return {s: v for s, v in hints.items() if v}
