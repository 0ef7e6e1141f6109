"""Casting single rays against a compiled scene: the closest hit the renderer would find.
For checks of the geometry (watertightness, BVH against the linear loop) and for tools."""
from __future__ import annotations

import dataclasses

import numpy as np

from .compile import CompiledScene
from .embree import attach
from .specialise import kernel_module


def closest_hits(scene: CompiledScene, origins, directions, bvh: bool | None = None):
    """(t, object id) of the closest hit of each ray (id -1: a miss). Directions are normalised
    here. bvh=False forces the linear loop over every object (the arrays stay the same), True
    the BVH (only where the scene has one); None: as the renderer decides."""
    o = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3)
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    d = np.ascontiguousarray(d / np.linalg.norm(d, axis=1, keepdims=True))
    features = scene.features
    if bvh is not None:
        if bvh and len(scene.geometry[13]) == 0:
            raise ValueError("bvh: this scene has no BVH (too few bounded objects)")
        features = dataclasses.replace(features, bvh=bvh)
    t = np.empty(len(o))
    ids = np.empty(len(o), dtype=np.int64)
    kernel_module(features).closest_hits(attach(scene), o, d, t, ids)
    return t, ids
