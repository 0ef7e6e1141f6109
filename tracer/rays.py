"""Casting single rays against a compiled scene: the closest hit the renderer would find.
For checks of the geometry (watertightness, BVH against the linear loop) and for tools."""
from __future__ import annotations

import dataclasses

import numpy as np

from .compile import CompiledScene
from .embree import attach
from .specialise import UNIVERSAL, checking_variant, kernel_module


def closest_hits(scene: CompiledScene, origins, directions, bvh: bool | None = None):
    """(t, object id) of the closest hit of each ray (id -1: a miss). Directions are normalised
    here. bvh=False forces the linear loop over every object (the arrays stay the same), True
    the BVH (only where the scene has one); None: as the renderer decides."""
    o = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3)
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    d = np.ascontiguousarray(d / np.linalg.norm(d, axis=1, keepdims=True))
    features = scene.features
    geometry = attach(scene)
    if bvh is not None:
        if bvh and len(scene.geometry[13]) == 0:
            raise ValueError("bvh: this scene has no BVH (too few bounded objects)")
        features = dataclasses.replace(features, bvh=bvh)
    variant = checking_variant(features)
    if variant == UNIVERSAL and not features.bvh:
        # The universal variant reads "through the BVH" off the BVH's arrays: empty, the loop.
        geometry = geometry[:12] + tuple(a[:0] for a in geometry[12:15]) + geometry[15:]
    t = np.empty(len(o))
    ids = np.empty(len(o), dtype=np.int64)
    kernel_module(variant).closest_hits(geometry, o, d, t, ids)
    return t, ids
