"""Shared helpers for the tests: scenes built in code and single-process renders."""
from __future__ import annotations

import functools
import io
import stat
import zipfile

import numpy as np

from tracer import Film, compile_scene, parse_scene, render_tile, tile_grid


def scene(objects, materials=None, camera=None, **render):
    data = {"objects": objects, "materials": materials or {}, "render": {"width": 16, "height": 16,
                                                                       "spp": 16, **render}}
    if camera:
        data["camera"] = camera
    return parse_scene(data)


def furnace(albedo, emission=1.0, **render):
    """The camera inside a closed sphere of the given albedo and emission: every pixel is
    emission / (1 - albedo)."""
    mat = {"type": "diffuse", "albedo": albedo, "emission": emission}
    return scene([{"type": "sphere", "center": [0, 0, 0], "radius": 10.0, "material": mat}], **render)


def render(sc, spp=None, tile_size=None, passes=None, backend=None, variant=None) -> Film:
    """Render in this process: every tile, passes of the given sizes (default one pass);
    backend: what triangles trace through (compile_scene's; None: Embree where it loads);
    variant: the kernel variant (render_tile's; "own": the scene's own, compiled if need be)."""
    compiled = compile_scene(sc, backend=backend)
    spp = compiled.spp if spp is None else spp
    passes = passes or [spp]
    film = Film(compiled.width, compiled.height)
    tiles = tile_grid(compiled.width, compiled.height, tile_size or max(compiled.width, compiled.height))
    start = 0
    for n in passes:
        for rect in tiles:
            prev = film.tile_state(rect) if start else None
            film.store(render_tile(compiled, rect.x0, rect.y0, rect.w, rect.h, start, n, prev,
                                   variant=compiled.features if variant == "own" else variant))
        start += n
    return film


def zscore(film: Film, expected: float, independent=True) -> float:
    """z of the image mean (all pixels and channels) against expected. Channels are treated as
    fully correlated (they share every path), which errs on the side of a smaller z."""
    mean = film.image().mean()
    var = film.variance_of_mean(independent).mean() / film.image()[..., 0].size
    return float((mean - expected) / np.sqrt(var))


class InlineBackend:
    """A pass-engine backend in this process: renders each task as it is submitted, or, with
    lifo, on a thread that always takes the newest task waiting (another finish order)."""

    def __init__(self, lifo: bool = False):
        import threading
        self.lifo = lifo
        self.stack = []
        self.ready = threading.Condition()
        if lifo:
            threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        from workers.task import run_tile_task
        while True:
            with self.ready:
                self.ready.wait_for(lambda: self.stack)
                future, task = self.stack.pop()
            future.set_result(run_tile_task(task))

    def submit(self, task, priority=0, fairness=0, share=""):
        from concurrent.futures import Future

        from workers.task import run_tile_task
        future = Future()
        if self.lifo:
            with self.ready:
                self.stack.append((future, task))
                self.ready.notify()
        else:
            future.set_result(run_tile_task(task))
        return future


def render_passes(sc, schedule, tile_size, *, adaptive=True, backend=None, film=None,
                  stop_after=None, save_to=None, block_size=None) -> Film:
    """The pass engine (workers.passes) over schedule, landing as the service does (and saving
    the film after each landing to save_to); stop_after: end once that many passes landed."""
    from workers.passes import run_passes
    compiled = compile_scene(sc)
    film = film or Film(compiled.width, compiled.height)
    passes = iter(schedule[film.passes_done:])

    def land(results, n, seconds):
        for r in results:
            film.store(r)
        film.spp_done += n
        film.passes_done += 1
        if save_to:
            film.save(save_to)
        return stop_after is not None and film.passes_done >= stop_after

    run_passes(backend or InlineBackend(), compiled,
               tile_grid(compiled.width, compiled.height, tile_size), film,
               lambda done: next(passes, 0), land, adaptive=adaptive,
               independent_samples=sc.render.sampler == "random",
               **({"block_size": block_size} if block_size else {}))
    return film


def zip_bytes(entries: dict, symlinks=()) -> bytes:
    """A zip of entries {name: data}, plus symlink entries (name, target) as a Unix zip tool
    writes them: the hostile archives of the upload and submission tests."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
        for name, target in symlinks:
            info = zipfile.ZipInfo(name)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(info, target)
    return buf.getvalue()


@functools.lru_cache(maxsize=1)
def _room_variant():
    from tracer import DEFAULT_SCENE, compile_scene, load_scene
    from tracer.specialise import kernel_features
    return kernel_features(compile_scene(load_scene(DEFAULT_SCENE)).features)


def compiled_for_the_session(features) -> bool:
    """Is this the variant of the room (the default scene), the one own variant the test
    session compiles (tests/prewarm.py)? The default run renders own variants of these only;
    every other feature set's own variant is compared under `-m slow`, and the default run
    renders those scenes on the universal kernel, the same bits."""
    from tracer.specialise import kernel_features
    return kernel_features(features) == _room_variant()
