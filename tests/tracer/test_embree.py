"""Triangles through Embree (tracer.embree, tracer.kernels.embree): on random rays Embree finds
the primitive the float64 watertight test (the BVH) finds, except stated ties; rays through
shared edges and vertices of closed meshes never leak, at any scale; rays leaving a surface do
not find it again; the image is the same bits across runs, tile sizes, worker counts and
processes; the kernel reloads from the disk cache in a new process; without Embree triangles
render through the BVH."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from tests.helpers import render
from tracer import closest_hits, compile_scene, parse_scene, render_tile
from tracer import constants as C
from tracer import embree
from tracer.embree import attach
from tracer.specialise import checking_variant, kernel_module

pytestmark = pytest.mark.skipif(not embree.available(), reason=embree.describe())

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
WHITE = {"type": "diffuse", "albedo": 0.5}


def mesh_object(vertices, faces, **extra):
    return {"type": "mesh", "vertices": np.asarray(vertices).tolist(),
            "faces": np.asarray(faces).tolist(), "material": WHITE, **extra}


def both(objects, base_dir=None):
    """The scene compiled for Embree and for the float64 BVH."""
    sc = parse_scene({"objects": objects}, base_dir=base_dir)
    e, b = compile_scene(sc, backend="embree"), compile_scene(sc, backend="bvh")
    assert e.features.embree and not b.features.embree and b.features.bvh
    return e, b


def closed_sphere():
    return trimesh.creation.icosphere(subdivisions=4)  # 5120 triangles


def open_hemisphere():
    ico = trimesh.creation.icosphere(subdivisions=4)
    keep = ico.vertices[ico.faces].mean(axis=1)[:, 2] > 0.0
    return trimesh.Trimesh(ico.vertices, ico.faces[keep], process=False)


def noisy_grid(n=64, seed=9):
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n))
    v = np.stack([x.ravel() + rng.normal(0, 0.004, n * n), y.ravel() + rng.normal(0, 0.004, n * n),
                  rng.normal(0, 0.02, n * n)], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    q = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], axis=-1).reshape(-1, 4)
    return trimesh.Trimesh(v, np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]), process=False)


def obj_objects(tmp_path):
    """A star-shaped blob written as OBJ by trimesh and read back through the scene format."""
    rng = np.random.default_rng(3)
    ico = trimesh.creation.icosphere(subdivisions=4)
    ico.vertices *= 1.0 + 0.1 * rng.random((len(ico.vertices), 1))
    ico.export(tmp_path / "blob.obj")
    return [{"type": "mesh", "file": "blob.obj", "material": WHITE,
             "transform": {"scale": 1.7, "rotate": [10, 20, 30], "translate": [0.3, -2.0, 1.5]}}]


def surface_points(tris, n, rng):
    """(points uniform by area on the triangles (nt, 9), their triangle)."""
    t = tris.reshape(-1, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    k = rng.choice(len(t), n, p=area / area.sum())
    b = rng.dirichlet([1.0, 1.0, 1.0], n)
    return np.einsum("ij,ijk->ik", b, t[k]), k


def edge_distance(tris, k, p):
    """Distance of each point p[i] from the nearest edge of triangle k[i]."""
    t = tris.reshape(-1, 3, 3)[k]
    best = np.full(len(p), np.inf)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        e = t[:, b] - t[:, a]
        s = np.clip(np.einsum("ij,ij->i", p - t[:, a], e) / np.einsum("ij,ij->i", e, e), 0, 1)
        best = np.minimum(best, np.linalg.norm(t[:, a] + s[:, None] * e - p, axis=1))
    return best


def random_rays(tris, n, rng):
    """Origins around the mesh's box, aimed at points of its surface (every fifth ray in any
    direction)."""
    v = tris.reshape(-1, 3)
    lo, hi = v.min(axis=0), v.max(axis=0)
    c, r = (lo + hi) / 2, (hi - lo).max()
    origins = c + rng.uniform(-r, r, (n, 3))
    aim, _ = surface_points(tris, n, rng)
    d = aim - origins
    d[::5] = rng.normal(size=(len(d[::5]), 3))
    return origins, d / np.linalg.norm(d, axis=1, keepdims=True)


def compare(e, b, origins, directions):
    """Embree's and the BVH's closest hits: t bit-identical where they name the same triangle;
    elsewhere a stated tie: the two hit points coincide to 1e-6 of the mesh's extent, or the one
    that hits meets its triangle within 1e-6 of the extent of an edge (a ray grazing a border or
    a silhouette edge, where float32 and float64 round to different sides). Returns the ties."""
    te, ie = closest_hits(e, origins, directions)
    tb, ib = closest_hits(b, origins, directions)
    tris = e.geometry[6]
    extent = e.geometry[15][embree.FRAME_EXTENT]
    same = ie == ib
    np.testing.assert_array_equal(te[same], tb[same])
    diff = np.flatnonzero(~same)
    pe = origins[diff] + directions[diff] * np.where(ie[diff] >= 0, te[diff], 0.0)[:, None]
    pb = origins[diff] + directions[diff] * np.where(ib[diff] >= 0, tb[diff], 0.0)[:, None]
    tol = 1e-6 * extent
    both_hit = (ie[diff] >= 0) & (ib[diff] >= 0)
    ok = both_hit & (np.linalg.norm(pe - pb, axis=1) <= tol)
    one = ~both_hit
    k = np.where(ie[diff] >= 0, ie[diff], ib[diff])
    p = np.where((ie[diff] >= 0)[:, None], pe, pb)
    near = np.zeros(len(diff), dtype=bool)
    if one.any():
        near[one] = edge_distance(tris, k[one], p[one]) <= tol
    bad = diff[~(ok | near)]
    assert len(bad) == 0, (f"{len(bad)} rays disagree beyond ties, e.g. rays {bad[:5]}: embree "
                           f"{ie[bad[:5]]} {te[bad[:5]]}, bvh {ib[bad[:5]]} {tb[bad[:5]]}")
    assert np.mean(ib >= 0) > 0.5  # most rays hit: the comparison is about hits
    return len(diff)


MESHES = {"closed": closed_sphere, "open": open_hemisphere, "noisy grid": noisy_grid}


def _agree(name, n, tmp_path):
    if name == "obj":
        e, b = both(obj_objects(tmp_path), base_dir=tmp_path)
    else:
        m = MESHES[name]()
        e, b = both([mesh_object(m.vertices, m.faces)])
    o, d = random_rays(e.geometry[6], n, np.random.default_rng(len(name)))
    ties = compare(e, b, o, d)
    assert ties <= 1e-3 * n, ties


@pytest.mark.parametrize("name", [*MESHES, "obj"])
def test_random_rays_find_the_bvh_primitive(name, tmp_path):
    _agree(name, 25_000, tmp_path)  # 100k rays over the four meshes


@pytest.mark.slow
@pytest.mark.parametrize("name", [*MESHES, "obj"])
def test_a_million_random_rays_find_the_bvh_primitive(name, tmp_path):
    _agree(name, 250_000, tmp_path)


def edge_and_vertex_targets(vertices, faces):
    edges = np.unique(np.sort(trimesh.geometry.faces_to_edges(np.asarray(faces)), axis=1), axis=0)
    v = np.asarray(vertices, dtype=np.float64)
    return np.concatenate([v, (v[edges[:, 0]] + v[edges[:, 1]]) / 2.0])


def leaks(scene, origin, targets):
    _, ids = closest_hits(scene, np.broadcast_to(origin, targets.shape), targets - origin)
    return int(np.count_nonzero(ids < 0))


@pytest.mark.parametrize("scale, shift", [(1.0, 0.0), (1e-4, 0.0), (1e8, 0.0), (1.0, 1e5),
                                          (1.0, 1e7), (3.0, -2e6)])
def test_rays_through_shared_edges_and_vertices_never_leak(scale, shift, tmp_path):
    """Closed meshes (an icosphere, a box, an OBJ blob) at scales and distances from the origin
    float32 alone cannot resolve: from inside (centre and off-centre) and from outside."""
    box = trimesh.creation.box()
    ico = trimesh.creation.icosphere(subdivisions=3)
    rng = np.random.default_rng(3)
    blob = trimesh.creation.icosphere(subdivisions=3)
    blob.vertices *= 1.0 + 0.1 * rng.random((len(blob.vertices), 1))
    for m in (ico, box, blob):
        v = m.vertices * scale + shift
        sc = compile_scene(parse_scene({"objects": [mesh_object(v, m.faces)]}))
        assert sc.features.embree
        targets = edge_and_vertex_targets(v, m.faces)
        centre = np.full(3, float(shift))
        for origin in (centre, centre + scale * np.array([0.1, -0.2, 0.3])):
            assert leaks(sc, origin, targets) == 0
        outside = centre + (targets - centre) * 3.0
        _, ids = closest_hits(sc, outside, targets - outside)
        assert np.all(ids >= 0)


@pytest.mark.parametrize("scale, shift", [(1e-4, 0.0), (1e8, 0.0), (1.0, 1e5), (1.0, 1e7)])
def test_far_and_scaled_meshes_find_the_bvh_primitive(scale, shift):
    """Embree alone got 0.3% of the primitives wrong for a 2-unit mesh at 1e5 and missed 45% at
    1e7 (issue 16); rebased and clipped in float64 it agrees with the BVH as at the origin."""
    m = closed_sphere()
    e, b = both([mesh_object(m.vertices * scale + shift, m.faces)])
    o, d = random_rays(e.geometry[6], 20_000, np.random.default_rng(4))
    assert compare(e, b, o, d) <= 20


def test_meshes_float32_cannot_resolve_stay_on_the_bvh():
    """A tiny triangle beside a huge one: float32 over their common extent has too few steps
    across the small one."""
    big = [[-1e6, -1e6, 0], [1e6, -1e6, 0], [0, 1e6, 0]]
    small = [[0, 0, 1], [1e-3, 0, 1], [0, 1e-3, 1]]
    tris = np.array([big, small], dtype=float).reshape(-1, 9)
    assert "shortest triangle edge" in embree.precision_problem(tris)
    sc = compile_scene(parse_scene({"objects": [
        {"type": "triangle", "vertices": t, "material": WHITE} for t in (big, small)]}))
    assert sc.features.triangles and not sc.features.embree
    assert embree.precision_problem(closed_sphere().triangles.reshape(-1, 9)) is None


def shadow_rays(scene, origins, directions, leaving, targets):
    n = len(origins)
    visible, closest = np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.int64)
    kernel_module(checking_variant(scene.features)).shadow_rays(attach(scene), origins, directions, leaving,
                                              np.zeros(n, dtype=np.bool_), targets, visible, closest)
    return visible, closest


@pytest.mark.parametrize("shift", [0.0, 1e6])
def test_rays_leaving_a_surface_do_not_find_it_again(shift):
    """Rays from points on the triangles (the float64 hit points a path continues from), in any
    direction, leaving their triangle: Embree finds what the BVH finds, never the triangle left,
    and differs only where the BVH finds a neighbour closer than EMBREE_TNEAR_REL of the extent
    (a ray from an edge grazing the next triangle, which tnear skips)."""
    rng = np.random.default_rng(11)
    g = noisy_grid(32)
    ico = closed_sphere()
    objects = [mesh_object(g.vertices + shift, g.faces),
               mesh_object(ico.vertices * 0.5 + [0, 0, 0.6] + shift, ico.faces)]
    e, b = both(objects)
    tris = e.geometry[6]
    n = 20_000
    p, k = surface_points(tris, n, rng)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    leaving = k.astype(np.int64)  # no spheres: triangle k is object k
    targets = np.full(n, -2, dtype=np.int64)
    _, ce = shadow_rays(e, p, d, leaving, targets)
    _, cb = shadow_rays(b, p, d, leaving, targets)
    assert not np.any(ce == leaving)
    diff = np.flatnonzero(ce != cb)
    extent = e.geometry[15][embree.FRAME_EXTENT]
    # Where they differ the BVH's hit is a neighbour within tnear (its plane's distance).
    t = tris.reshape(-1, 3, 3)[cb[diff]]
    nrm = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    t_bvh = np.einsum("ij,ij->i", t[:, 0] - p[diff], nrm) / np.einsum("ij,ij->i", d[diff], nrm)
    assert np.all(cb[diff] >= 0)
    assert np.all(np.abs(t_bvh) <= 2 * C.EMBREE_TNEAR_REL * extent), t_bvh
    assert len(diff) <= 0.01 * n
    assert np.mean(cb >= 0) > 0.2


def test_light_visible_is_closest_hit_is_target_with_embree():
    """cornell_quad (triangle lights) with Embree: the shadow ray's occlusion test gives the
    closest-hit answer."""
    scene = compile_scene(parse_scene(json.loads((DATA / "cornell_quad.json").read_text())))
    assert scene.features.embree
    g = scene.geometry
    tris, ns = g[6], len(g[0])
    lights = g[5][g[5] >= ns]  # the triangle lights
    rng = np.random.default_rng(7)
    n = 4000
    lo, hi = tris.reshape(-1, 3).min(axis=0), tris.reshape(-1, 3).max(axis=0)
    origins = rng.uniform(lo, hi, size=(n, 3))
    targets = lights[rng.integers(0, len(lights), n)]
    aim = np.einsum("ij,ijk->ik", rng.dirichlet([1.0, 1.0, 1.0], n),
                    tris[targets - ns].reshape(-1, 3, 3))
    d = aim - origins
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    leaving = np.full(n, -1, dtype=np.int64)
    visible, closest = shadow_rays(scene, origins, d, leaving, targets)
    np.testing.assert_array_equal(visible, closest == targets)
    assert 0.05 < visible.mean() < 0.95


def quad(width=24, height=24, spp=4):
    d = json.loads((DATA / "cornell_quad.json").read_text())
    d["render"].update(width=width, height=height, spp=spp)
    return parse_scene(d)


def test_same_bits_across_runs_and_tile_sizes_and_one_build_per_scene():
    sc = quad()
    compiled = compile_scene(sc)
    assert compiled.features.embree
    builds = embree.builds
    a = render(sc, tile_size=24).image()
    b = render(sc, tile_size=8, passes=[1, 3]).image()
    assert embree.builds - builds <= 1  # one build for this scene in this process, not per tile
    render_tile(compiled, 0, 0, 4, 4, 0, 1)
    assert embree.builds - builds <= 1
    assert np.array_equal(a, b)
    assert np.isfinite(a).all() and a.mean() > 0


def test_same_bits_with_one_and_two_workers():
    from workers import LocalPool, TileTask  # noqa: PLC0415 (tests may use every layer)
    from tracer import Film, tile_grid
    compiled = compile_scene(quad())
    want = render(quad(), tile_size=8).image()
    for n in (1, 2):
        pool = LocalPool(n)
        try:
            film = Film(compiled.width, compiled.height)
            futures = [pool.submit(TileTask(compiled, r, 0, compiled.spp))
                       for r in tile_grid(compiled.width, compiled.height, 8)]
            for f in futures:
                film.store(f.result(timeout=300))
            assert np.array_equal(film.image(), want), n
        finally:
            pool.shutdown()


_CHILD = """
import hashlib, json, sys
from tracer import compile_scene, parse_scene, render_tile, triangle_backend
from tracer.specialise import rendering_variant, tile_kernel
d = json.load(open(sys.argv[1]))
d["render"].update(width=12, height=12, spp=2)
sc = compile_scene(parse_scene(d))
r = render_tile(sc, 0, 0, 12, 12, 0, 2)
k = tile_kernel(rendering_variant(sc.features))  # the universal one in the test session
print(json.dumps({"embree": sc.features.embree, "backend": triangle_backend(),
                  "hash": hashlib.sha256(r.state.sum_a.tobytes() + r.state.sum_b.tobytes()).hexdigest(),
                  "hits": sum(k.stats.cache_hits.values()), "misses": sum(k.stats.cache_misses.values())}))
"""


def child(env=None):
    out = subprocess.run([sys.executable, "-c", _CHILD, str(DATA / "cornell_quad.json")],
                         env={**os.environ, **(env or {})}, cwd=ROOT, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_kernel_reloads_from_the_disk_cache_in_another_process():
    """The Embree calls take the function's address at run time: a second process (the library
    mapped elsewhere) loads the cached machine code and renders the same bits."""
    first, second = child(), child()
    assert first["embree"] and second["embree"]
    assert second["hits"] >= 1 and second["misses"] == 0
    assert first["hash"] == second["hash"]


@pytest.mark.parametrize("env", [{C.EMBREE_ENV: "off"},
                                 {C.EMBREE_LIBRARY_ENV: "/nonexistent/libembree4.so.4"}],
                         ids=["turned off", "broken library"])
def test_without_embree_triangles_render_through_the_bvh(env):
    got = child(env)
    assert not got["embree"] and got["backend"].startswith("float64 BVH (Embree unavailable")
    d = json.loads((DATA / "cornell_quad.json").read_text())
    d["render"].update(width=12, height=12, spp=2)
    r = render_tile(compile_scene(parse_scene(d), backend="bvh"), 0, 0, 12, 12, 0, 2)
    import hashlib
    assert got["hash"] == hashlib.sha256(r.state.sum_a.tobytes() + r.state.sum_b.tobytes()).hexdigest()
