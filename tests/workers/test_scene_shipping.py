"""A compiled scene travels to each worker once: later tasks name it by key, and a worker that
no longer holds it asks for it again."""
import numpy as np

from tests.helpers import scene
from tracer import Rect, compile_scene, render_tile
from workers import LocalPool, TileTask
from workers.task import SCENE_CACHE_SIZE, SceneCache, SceneRef

WHITE = {"type": "diffuse", "albedo": 0.5, "emission": 0.5}


def small(seed: int):
    return compile_scene(scene([{"type": "sphere", "center": [0, 0, -3], "radius": 1, "material": WHITE}],
                               width=8, height=8, spp=2, seed=seed))


def test_scene_cache_resolves_references_and_forgets_the_oldest():
    cache = SceneCache(size=2)
    a, b, c = small(1), small(2), small(3)
    assert len({a.key, b.key, c.key}) == 3 and small(1).key == a.key
    task = TileTask(a, Rect(0, 0, 8, 8), 0, 2)
    assert cache.resolve(task.by_reference()) is None
    assert cache.resolve(task) is task
    assert cache.resolve(task.by_reference()).scene is a
    cache.resolve(TileTask(b, Rect(0, 0, 8, 8), 0, 2))
    cache.resolve(TileTask(c, Rect(0, 0, 8, 8), 0, 2))
    assert cache.resolve(task.by_reference()) is None  # a was the least recently used
    assert isinstance(task.by_reference().scene, SceneRef)


def test_pool_sends_each_scene_once_and_again_after_the_worker_dropped_it():
    scenes = [small(seed) for seed in range(SCENE_CACHE_SIZE + 2)]
    pool = LocalPool(1)
    try:
        rect = Rect(0, 0, 8, 8)
        # Every scene once, then the first again: by then the worker has dropped it from its
        # cache, answers "missing", and the pool sends it whole.
        for s in scenes + scenes[:1] + scenes[:1]:
            got = pool.submit(TileTask(s, rect, 0, 2)).result(timeout=120)
            want = render_tile(s, 0, 0, 8, 8, 0, 2)
            assert np.array_equal(got.state.sum_a, want.state.sum_a)
        assert pool._workers[0].scenes == {s.key for s in scenes}
    finally:
        pool.shutdown()
