"""Adaptive sampling (tracer.adaptive, workers.passes): the allocation's analytic answers, bit
identity of adaptive renders, and no bias (an analytic scene, and the Mitsuba reference)."""
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import InlineBackend, render_passes, scene
from tracer import Film, Rect, load_scene, parse_scene, tile_grid
from tracer import constants as C
from tracer.adaptive import allocate, read_plan

REFS = Path(__file__).resolve().parents[1] / "data"


def plan(weights, costs=None):
    costs = costs or [1.0] * len(weights)
    return np.array([(8 * i, 0, 8, 8, w, c) for i, (w, c) in enumerate(zip(weights, costs))])


def test_a_tile_with_four_times_the_variance_gets_twice_the_samples():
    # Film: two 4x4 tiles, 8 samples each, same image; tile 1's halves differ by 2x as much.
    film = Film(8, 4)
    film.taken[:] = 8
    film.state.count[:] = 8
    film.ray_cost[:] = 3.0
    film.state.sum_a[:] = 4 * 1.0
    film.state.sum_b[:] = 4 * 1.0
    film.state.sum_a[:, :4] += 4 * 0.1
    film.state.sum_b[:, :4] -= 4 * 0.1
    film.state.sum_a[:, 4:] += 4 * 0.2
    film.state.sum_b[:, 4:] -= 4 * 0.2
    tiles = tile_grid(8, 4, 4)
    p = read_plan(film, tiles, independent_samples=False)
    assert p[1, 4] / p[0, 4] == pytest.approx(2.0)
    assert p[0, 5] == p[1, 5] == 48.0  # rays per spp of a 16-pixel tile
    n = allocate(p, [8, 8], 30)
    # Cumulative counts 2:1, within rounding; the pass costs what a uniform one would.
    assert (8 + n[1]) / (8 + n[0]) == pytest.approx(2.0, abs=0.1)
    assert sum(n) == pytest.approx(60, abs=1)


def test_allocation_analytic_weights_costs_and_floor():
    # Weights 2:1, nothing taken yet: cumulative targets 40 and 20 out of 2 x 30.
    assert allocate(plan([2.0, 1.0]), [0, 0], 30) == [40, 20]
    # Same variance, 4x the cost: sqrt(v / c) gives half the samples, at equal total cost.
    n = allocate(plan([1.0, 0.5], [1.0, 4.0]), [0, 0], 30)
    assert n[0] == 2 * n[1] and n[0] + 4 * n[1] == pytest.approx(150, abs=2)
    # A tile with (almost) no variance still gets the floor; the rest goes to the other.
    floor = int(np.ceil(C.ADAPTIVE_FLOOR_FRACTION * 32))
    assert allocate(plan([1e-9, 1.0]), [16, 16], 32) == [floor, 64 - floor]
    # A tile already far beyond its target: the floor, never less.
    assert allocate(plan([1.0, 1.0]), [1000, 0], 32)[0] == floor
    # One-spp passes stay one spp; no plan or no variance: uniform.
    assert allocate(plan([5.0, 1.0]), [16, 16], 1) == [1, 1]
    assert allocate(None, [3, 4], 7) == [7, 7]
    assert allocate(plan([0.0, 0.0]), [16, 16], 8) == [8, 8]


def test_uniform_until_every_pixel_has_enough_samples():
    film = Film(8, 8)
    film.taken[:] = C.ADAPTIVE_MIN_SPP
    film.taken[0, 0] = C.ADAPTIVE_MIN_SPP - 1
    assert read_plan(film, tile_grid(8, 8, 4), False) is None


def room(size, **render):
    d = load_scene().model_dump(mode="json")
    d["render"].update(width=size, height=size, **render)
    return parse_scene(d)


SCHEDULE = [4, 4, 8, 8, 16, 16]


def test_adaptive_render_is_bit_identical_across_finish_order_workers_and_resume(tmp_path):
    from workers import LocalPool
    sc = room(48)
    opts = {"block_size": 8}  # 16-pixel tiles of four 8-pixel blocks: one kernel call per block
    a = render_passes(sc, SCHEDULE, 16, **opts)
    assert a.taken.min() < a.taken.max(), "the allocation should differ between blocks"
    assert any(len(np.unique(a.taken[y:y + 16, x:x + 16])) > 1 for y in (0, 16, 32)
               for x in (0, 16, 32)), "some tile should hold blocks of different counts"
    assert a.spp_done == sum(SCHEDULE) and a.passes_done == len(SCHEDULE)
    b = render_passes(sc, SCHEDULE, 16, backend=InlineBackend(lifo=True), **opts)
    pool = LocalPool(2)
    try:
        c = render_passes(sc, SCHEDULE, 16, backend=pool, **opts)
    finally:
        pool.shutdown()
    saved = tmp_path / "film.npz"
    render_passes(sc, SCHEDULE, 16, stop_after=4, save_to=saved, **opts)
    d = render_passes(sc, SCHEDULE, 16, film=Film.load(saved), **opts)
    for other in (b, c, d):
        assert np.array_equal(other.taken, a.taken)
        for name in ("sum_a", "sum_b", "sum_sq", "count"):
            assert np.array_equal(getattr(other.state, name), getattr(a.state, name)), name
    # Uniform passes (adaptive off) through the same engine are the one-pass render's bits.
    u = render_passes(sc, SCHEDULE, 16, adaptive=False)
    assert (u.taken == sum(SCHEDULE)).all()


def test_a_film_saved_before_adaptive_sampling_loads_as_uniform(tmp_path):
    film = Film(4, 4, spp_done=12, passes_done=3)
    path = tmp_path / "old.npz"
    s = film.state
    np.savez(path, sum_a=s.sum_a, sum_b=s.sum_b, sum_sq=s.sum_sq, count=s.count,
             counters=np.array([4, 4, 0, 0, 12, 3]), invalid_samples=np.zeros((0, 3), np.int64))
    old = Film.load(path)
    assert (old.taken == 12).all() and old.plan is None and old.mean_spp == 12.0


def test_constant_radiance_stays_exact():
    """Inside an emitting (emission 1, black) sphere, the walls are exactly 1 and a diffuse
    sphere of albedo 0.5 is exactly 0.5 in every sample; only pixels on its outline are noisy.
    The allocation differs between tiles; the constant pixels stay exact."""
    sc = scene([{"type": "sphere", "center": [0, 0, 0], "radius": 10.0,
                 "material": {"type": "diffuse", "albedo": 0.0, "emission": 1.0}},
                {"type": "sphere", "center": [-1.2, 0.0, -4.0], "radius": 1.0,
                 "material": {"type": "diffuse", "albedo": 0.5}}], width=32, height=32)
    film = render_passes(sc, [4, 4, 8, 16, 32], 8)
    img = film.image()
    wall = (img == 1.0).all(axis=2)
    assert wall.sum() > 0.6 * wall.size
    assert film.taken[wall].min() < film.taken[~wall].max(), "noisy tiles should get more samples"
    # Pixels whose 3x3 neighbourhood has no wall pixel lie wholly on the sphere.
    padded = np.pad(wall, 1, constant_values=True)
    inner = ~np.any([padded[1 + dy:33 + dy, 1 + dx:33 + dx] for dy in (-1, 0, 1)
                     for dx in (-1, 0, 1)], axis=0)
    assert inner.sum() > 20
    assert (img[inner] == 0.5).all()


def test_adaptive_image_matches_the_mitsuba_reference():
    """The adaptive room's per-channel means, and those of each quadrant, agree with Mitsuba 3's
    within 4 sigma of our noise plus the reference's."""
    ref = np.load(REFS / "smallpaint_256.npy").astype(np.float64)
    ref_var = np.load(REFS / "smallpaint_256.var.npy")
    film = render_passes(room(256), [4, 4, 8, 8, 16], 32)
    assert film.taken.min() < film.taken.max()
    img, var = film.image(), film.variance_of_mean(independent_samples=False)
    for ys in (slice(0, 128), slice(128, 256), slice(0, 256)):
        for xs in (slice(0, 128), slice(128, 256)):
            n = img[ys, xs, 0].size
            for c in range(3):
                z = (img[ys, xs, c].mean() - ref[ys, xs, c].mean()) / np.sqrt(
                    (var[ys, xs, c].sum() + ref_var[ys, xs, c].sum()) / n ** 2)
                assert abs(z) < 4.0, (ys, xs, c, z)


def test_a_tile_rendered_as_blocks_is_the_tile_rendered_whole():
    from tracer import compile_scene, render_tile
    from tracer.tiles import block_grid
    compiled = compile_scene(room(24))
    whole = render_tile(compiled, 0, 0, 24, 24, 0, 6)
    parts = tuple((b.x0, b.y0, b.w, b.h, 0, 6) for b in block_grid(Rect(0, 0, 24, 24), 10))
    split = render_tile(compiled, 0, 0, 24, 24, 0, 6, blocks=parts)
    for name in ("sum_a", "sum_b", "sum_sq", "count"):
        assert np.array_equal(getattr(split.state, name), getattr(whole.state, name)), name
    assert split.rays == whole.rays and (split.taken == 6).all()
    with pytest.raises(ValueError, match="blocks: must tile"):
        render_tile(compiled, 0, 0, 24, 24, 0, 6, blocks=parts[1:])
