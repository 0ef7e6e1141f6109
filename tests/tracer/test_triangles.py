"""Ray/triangle intersection: watertight at shared edges and vertices, the BVH finds exactly
what the linear loop finds, and scenes without triangles render as before, bit for bit. These are
the float64 backend's (compiled with backend="bvh"; Embree's are tests/tracer/test_embree.py)."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import trimesh

from tests.helpers import compiled_for_the_session, render
from tracer import closest_hits, compile_scene, load_scene, parse_scene
from tracer.bvh import LEAF

DATA = Path(__file__).resolve().parents[1] / "data"
WHITE = {"type": "diffuse", "albedo": 0.5}


def mesh_scene(vertices, faces, **extra):
    return compile_scene(parse_scene({"objects": [
        {"type": "mesh", "vertices": np.asarray(vertices).tolist(),
         "faces": np.asarray(faces).tolist(), "material": WHITE, **extra}]}), backend="bvh")


def edge_and_vertex_targets(vertices, faces):
    """Every vertex and every edge midpoint (each shared by two or more triangles)."""
    edges = trimesh.geometry.faces_to_edges(np.asarray(faces))
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    v = np.asarray(vertices, dtype=np.float64)
    return np.concatenate([v, (v[edges[:, 0]] + v[edges[:, 1]]) / 2.0])


def leaks(scene, origins, targets, bvh):
    _, ids = closest_hits(scene, np.broadcast_to(origins, targets.shape), targets - origins, bvh=bvh)
    return int(np.count_nonzero(ids < 0))


@pytest.mark.parametrize("bvh", [False, True])
def test_closed_icosphere_does_not_leak_from_inside_or_outside(bvh):
    ico = trimesh.creation.icosphere(subdivisions=3)
    scene = mesh_scene(ico.vertices, ico.faces)
    targets = edge_and_vertex_targets(ico.vertices, ico.faces)
    assert len(targets) > 2500
    # From the centre out through every vertex and edge: a closed mesh must be hit.
    assert leaks(scene, np.zeros(3), targets, bvh) == 0
    # From off-centre points inside, and from outside towards each target.
    for origin in ([0.1, -0.2, 0.3], [-0.31, 0.05, 0.0]):
        assert leaks(scene, np.array(origin), targets, bvh) == 0
    assert leaks(scene, targets * 3.0, targets, bvh) == 0


@pytest.mark.parametrize("bvh", [False, True])
def test_noisy_grid_does_not_leak(bvh):
    rng = np.random.default_rng(9)
    n = 24
    x, y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n))
    v = np.stack([x.ravel() + rng.normal(0, 0.01, n * n), y.ravel() + rng.normal(0, 0.01, n * n),
                  rng.normal(0, 0.02, n * n)], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    quads = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], axis=-1).reshape(-1, 4)
    scene = mesh_scene(v, quads)
    faces = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    targets = edge_and_vertex_targets(v, faces)
    inner = np.all(np.abs(targets[:, :2]) < 0.9, axis=1)  # border edges have one triangle
    targets = targets[inner]
    # Steep views only: seen at a grazing angle a fold of the grid is a silhouette, and there a
    # ray through an edge midpoint (rounded off the edge) may miss both triangles rightly.
    for origin in ([0, 0, 5], [0.7, -0.4, 3], [-1, 0.5, -4]):
        assert leaks(scene, np.array(origin, dtype=float), targets, bvh) == 0


def test_obj_written_by_trimesh_does_not_leak(tmp_path):
    rng = np.random.default_rng(3)
    ico = trimesh.creation.icosphere(subdivisions=3)
    ico.vertices *= 1.0 + 0.1 * rng.random((len(ico.vertices), 1))  # star-shaped about 0
    ico.export(tmp_path / "blob.obj")
    shift = np.array([0.3, -2.0, 1.5])
    scene = compile_scene(parse_scene({"objects": [
        {"type": "mesh", "file": "blob.obj", "material": WHITE,
         "transform": {"scale": 1.7, "rotate": [10, 20, 30], "translate": shift.tolist()}}]},
        base_dir=tmp_path), backend="bvh")
    tris = scene.geometry[6].reshape(-1, 3, 3)
    # The transformed vertices, exactly as stored (shared ones identical): targets from them.
    v, inverse = np.unique(tris.reshape(-1, 3), axis=0, return_inverse=True)
    faces = inverse.reshape(-1, 3)
    assert len(v) == len(ico.vertices)
    targets = edge_and_vertex_targets(v, faces)
    for bvh in (False, True):
        assert leaks(scene, shift, targets, bvh) == 0


def test_bvh_and_linear_loop_find_the_identical_closest_hit():
    rng = np.random.default_rng(5)
    centres = rng.uniform(-3, 3, (400, 3))
    tris = centres[:, None, :] + rng.normal(0, 0.4, (400, 3, 3))
    objects = [{"type": "triangle", "vertices": t.tolist(), "material": WHITE} for t in tris]
    objects += [{"type": "sphere", "center": c.tolist(), "radius": float(r), "material": WHITE}
                for c, r in zip(rng.uniform(-3, 3, (60, 3)), rng.uniform(0.05, 0.5, 60))]
    objects.append({"type": "plane", "point": [0, -4, 0], "normal": [0, 1, 0], "material": WHITE})
    ico = trimesh.creation.icosphere(subdivisions=2)
    objects.append({"type": "mesh", "vertices": ico.vertices.tolist(), "faces": ico.faces.tolist(),
                    "material": WHITE, "transform": {"translate": [0, 0, 5]}})
    scene = compile_scene(parse_scene({"objects": objects}), backend="bvh")
    assert scene.features.bvh
    origins = rng.uniform(-5, 5, (20000, 3))
    directions = rng.normal(size=(20000, 3))
    # And rays from inside the icosphere through its vertices.
    origins[:500] = [0, 0, 5]
    directions[:500] = ico.vertices[rng.integers(0, len(ico.vertices), 500)]
    t_bvh, id_bvh = closest_hits(scene, origins, directions, bvh=True)
    t_lin, id_lin = closest_hits(scene, origins, directions, bvh=False)
    assert np.array_equal(id_bvh, id_lin)
    assert np.array_equal(t_bvh, t_lin)
    assert 0.2 < np.mean(id_lin >= 0) < 1.0 and np.all(id_lin[:500] >= 0)
    # They are two paths, whichever variant casts the rays: with the BVH's root made an empty
    # leaf behind its back, bvh=True finds the plane alone, bvh=False every hit as before.
    nodes = scene.geometry[13].copy()
    nodes[0] = (0, 0, LEAF)
    broken = dataclasses.replace(scene, geometry=scene.geometry[:13] + (nodes,) + scene.geometry[14:])
    _, id_broken = closest_hits(broken, origins, directions, bvh=True)
    _, id_loop = closest_hits(broken, origins, directions, bvh=False)
    assert np.array_equal(id_loop, id_lin) and not np.array_equal(id_broken, id_lin)


def no_triangles_cases():
    """(key, scene dict, stored image) of each case of tests/data/no_triangles_base.npz, the
    scene set up as it was rendered.

    The file was rendered by the commit before triangles (6bd3630) with the same settings, and
    the triangle work matched it bit for bit. The Sobol' work then moved next-event estimation's
    light sample onto one dimension pair, which changes Halton's NEE images by design: the file
    was rendered again right after that merge (halton, whose default it was at 6bd3630), so it
    keeps guarding sphere scenes against unintended change. It was rendered again when the
    kernels' fused multiply-adds became explicit (kernels.vec.fma), and again when the samplers'
    azimuths moved from libm's cos and sin to kernels.trig: both moved last bits on purpose
    (the trig change by at most 4e-14 of a pixel's value)."""
    base = np.load(DATA / "no_triangles_base.npz")
    for key in base.files:
        name, integrator = key.split(":")
        d = load_scene(name).model_dump(mode="json")
        if load_scene(name).render.sampler.value == "sobol":
            d["render"]["sampler"] = "halton"  # the scene left it to the default of 6bd3630
        d["render"].update(width=48, height=48, spp=8, integrator=integrator)
        yield key, d, base[key]


def _scenes_without_triangles_render_bit_identical_to_before(every: bool) -> int:
    checked = 0
    for key, d, expected in no_triangles_cases():
        compiled = compile_scene(parse_scene(d))
        assert not compiled.features.triangles and not compiled.features.bvh
        if not every and not compiled_for_the_session(compiled.features):
            continue  # on the universal kernel: test_universal_kernel
        assert np.array_equal(render(parse_scene(d), variant="own").image(), expected), key
        checked += 1
    return checked


def test_scenes_without_triangles_render_bit_identical_to_before():
    """The cases of the room's own variant (the one the session compiles); every case renders
    its stored image on the universal kernel in the default run (test_universal_kernel)."""
    assert _scenes_without_triangles_render_bit_identical_to_before(every=False) >= 1


@pytest.mark.slow
def test_scenes_without_triangles_render_bit_identical_to_before_on_their_own_variants():
    assert _scenes_without_triangles_render_bit_identical_to_before(every=True) >= 4
