"""Bit-identical images whatever the tile size, the pass split or the worker count."""
import numpy as np
import pytest

from tests.helpers import render
from tracer import compile_scene, load_scene, parse_scene, render_tile, replay
from tracer.tiles import TileState
from workers import LocalPool
from workers.farm import render_image


def _room(sampler, integrator="nee", w=40, h=30, spp=6):
    d = load_scene().model_dump(mode="json")
    d["render"].update(width=w, height=h, spp=spp, sampler=sampler, integrator=integrator)
    return parse_scene(d)


def _same(a, b):
    for x, y in zip((a.state.sum_a, a.state.sum_b, a.state.sum_sq, a.state.count),
                    (b.state.sum_a, b.state.sum_b, b.state.sum_sq, b.state.count)):
        assert np.array_equal(x, y)
    assert a.rays == b.rays
    assert np.array_equal(a.image(), b.image())


@pytest.mark.parametrize("sampler", ["sobol", "random", "halton", "painterly"])
def test_tile_size_and_pass_split_do_not_change_a_bit(sampler):
    sc = _room(sampler)
    reference = render(sc, tile_size=64)
    _same(reference, render(sc, tile_size=7))
    _same(reference, render(sc, tile_size=16, passes=[1, 2, 3]))
    _same(reference, render(sc, tile_size=13, passes=[1, 1, 1, 1, 1, 1]))


def test_seed_changes_the_image():
    a = render(_room("random"))
    d = _room("random").model_dump(mode="json")
    d["render"]["seed"] = 1
    b = render(parse_scene(d))
    assert not np.array_equal(a.image(), b.image())


def test_worker_count_does_not_change_a_bit():
    compiled = compile_scene(_room("sobol", w=48, h=32, spp=4))
    reference = render(_room("sobol", w=48, h=32, spp=4))
    for workers, tile in ((1, 16), (2, 8), (2, 48)):
        pool = LocalPool(workers)
        try:
            _same(reference, render_image(compiled, pool, tile))
        finally:
            pool.shutdown()


def test_replay_gives_the_tile_kernels_sample():
    """A replay (the tile kernel on one pixel and one sample, with a path log) traces the same
    path as rendering the tile: each sample's radiance and rays, bit for bit, over pixels and
    samples of both halves (even to sum_a, odd to sum_b)."""
    sc = compile_scene(_room("sobol", w=12, h=9))
    for x, y in [(0, 0), (5, 4), (11, 8)]:
        for s in range(3):
            tile = render_tile(sc, x, y, 1, 1, s, 1, start=TileState.empty(1, 1))  # zeros
            rep = replay(sc, x, y, s)
            half = tile.state.sum_a if s % 2 == 0 else tile.state.sum_b
            assert tile.state.count[0, 0] == 1  # a valid sample (the room has no invalid ones)
            assert tuple(half[0, 0]) == rep.radiance
            assert tile.rays == rep.rays
            assert len(rep.vertices) >= 1
