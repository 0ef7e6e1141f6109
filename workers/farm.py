"""Render a whole image on a pool: every tile, all samples, results stored in a Film."""
from __future__ import annotations

import time
from typing import Callable

from tracer import CompiledScene, Film, TileResult, tile_grid

from .local import LocalPool
from .passes import run_passes
from .task import TileTask


def warm_pool(pool: LocalPool, scene: CompiledScene) -> float:
    """Have every worker load (or compile) the scene's kernel; returns seconds taken. One tiny
    task per worker: each worker holds one task at a time, so each gets one."""
    t0 = time.perf_counter()
    rect = tile_grid(scene.width, scene.height, 1)[0]
    futures = [pool.submit(TileTask(scene, rect, 0, 1)) for _ in range(pool.size)]
    for f in futures:
        f.result()
    return time.perf_counter() - t0


def render_image(scene: CompiledScene, pool: LocalPool, tile_size: int, spp: int | None = None,
                 on_tile: Callable[[TileResult], None] | None = None) -> Film:
    """All tiles, spp samples each (default the scene's), in one pass."""
    return render_progressive(scene, pool, tile_size, [scene.spp if spp is None else spp],
                              on_tile=on_tile)


def render_progressive(scene: CompiledScene, pool: LocalPool, tile_size: int,
                       schedule: list[int],
                       on_pass: Callable[[Film, float], bool] | None = None,
                       on_tile: Callable[[TileResult], None] | None = None,
                       adaptive: bool = False, independent_samples: bool = False) -> Film:
    """Passes of schedule[k] spp over every tile (pipelined, workers.passes; adaptive: each
    pass's samples allocated over the tiles, tracer.adaptive). After each pass
    on_pass(film, seconds of rendering so far) may return True to stop early."""
    film = Film(scene.width, scene.height)
    elapsed = 0.0

    passes = iter(schedule)

    def land(results, n: int, seconds: float) -> bool:
        nonlocal elapsed
        for r in results:
            film.store(r)
        film.spp_done += n
        film.passes_done += 1
        elapsed += seconds
        return bool(on_pass and on_pass(film, elapsed))

    run_passes(pool, scene, tile_grid(scene.width, scene.height, tile_size), film,
               lambda done: next(passes, 0), land, on_result=on_tile, adaptive=adaptive,
               independent_samples=independent_samples)
    return film
