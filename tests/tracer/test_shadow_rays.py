"""The shadow ray's any-hit test (kernels.integrator.light_visible) gives the closest-hit answer:
visible exactly when the target is the closest hit, for rays aimed at the lights, rays that
start on a surface (entering it or not) and rays that miss."""
import json
from pathlib import Path

import numpy as np
import pytest

from tracer import compile_scene, load_scene, parse_scene
from tracer.embree import attach
from tracer.specialise import checking_variant, kernel_module

DATA = Path(__file__).resolve().parents[1] / "data"


def scenes():
    room = load_scene("smallpaint.json")
    quad = parse_scene(json.loads((DATA / "cornell_quad.json").read_text()))
    return {"room (sphere light, planes)": room, "cornell_quad (triangle lights)": quad}


@pytest.mark.parametrize("name", list(scenes()))
def test_light_visible_is_closest_hit_is_target(name):
    scene = compile_scene(scenes()[name])
    assert not scene.features.bvh
    g = attach(scene)  # with this process's Embree scene where triangles use Embree
    spheres, tris, lights = g[0], g[6], g[5]
    ns, nt, n_objects = len(spheres), len(tris), len(spheres) + len(tris) + len(g[3])
    rng = np.random.default_rng(7)
    n = 4000
    # Origins on and between the objects: points of the scene's bounding region.
    pts = np.concatenate([spheres[:, :3], tris.reshape(-1, 3)]) if nt else spheres[:, :3]
    lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
    origins = rng.uniform(lo, hi, size=(n, 3))
    targets = lights[rng.integers(0, len(lights), n)]
    aim = np.empty((n, 3))
    for r, s in enumerate(targets):
        if s < ns:
            aim[r] = spheres[s, :3] + spheres[s, 3] * rng.uniform(-1.0, 1.0, 3)
        else:
            b = rng.dirichlet([1.0, 1.0, 1.0])
            aim[r] = b @ tris[s - ns].reshape(3, 3)
    directions = aim - origins
    directions[n // 2:] = rng.normal(size=(n - n // 2, 3))  # half of them in any direction
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    leaving = np.where(rng.random(n) < 0.5, rng.integers(0, n_objects, n), -1)
    inward = rng.random(n) < 0.5
    visible = np.empty(n, dtype=np.bool_)
    closest = np.empty(n, dtype=np.int64)
    kernel_module(checking_variant(scene.features)).shadow_rays(g, origins, directions, leaving, inward, targets,
                                              visible, closest)
    np.testing.assert_array_equal(visible, closest == targets)
    assert 0.05 < visible.mean() < 0.95  # both answers are tested
