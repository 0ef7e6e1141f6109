"""Tile rectangles, pass schedules, and rendering one tile.

A tile task is (rectangle, sample range, running sums). Each pixel's running sums continue in
sample order from where the previous pass stopped: float addition is not associative, so summing
each pass on its own and adding the passes would make the image depend on how the samples were
split into passes. Continuing the sums makes it bit-identical whatever the tile size, the pass
split, the worker count or the order in which tiles finish.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import constants as C
from .compile import CompiledScene
from .specialise import mark_ready, tile_kernel


@dataclass(frozen=True)
class Rect:
    x0: int
    y0: int
    w: int
    h: int


def tile_grid(width: int, height: int, tile_size: int = C.DEFAULT_TILE_SIZE) -> list[Rect]:
    """Row-major tiles of tile_size x tile_size (smaller at the right and bottom edges)."""
    if tile_size < 1:
        raise ValueError("tile_size: must be >= 1")
    return [Rect(x, y, min(tile_size, width - x), min(tile_size, height - y))
            for y in range(0, height, tile_size) for x in range(0, width, tile_size)]


def pass_schedule(spp: int, first: int = 1, growth: float = 2.0, largest: int = 64) -> list[int]:
    """Samples per pixel of each progressive pass: a small first pass for a fast preview, then
    passes growing by growth up to largest, summing exactly to spp."""
    passes, done, size = [], 0, max(1, first)
    while done < spp:
        n = min(size, spp - done)
        if spp - done - n < n // 2:
            n = spp - done  # fold a small remainder into this pass
        passes.append(n)
        done += n
        size = min(largest, max(size + 1, int(size * growth)))
    return passes


@dataclass
class TileState:
    """Running per-pixel sums of one rectangle: what a film stores and a tile task continues."""
    sum_a: np.ndarray   # (h, w, 3) sum of even-index samples
    sum_b: np.ndarray   # (h, w, 3) sum of odd-index samples
    sum_sq: np.ndarray  # (h, w, 3) sum of squares (the mergeable second moment)
    count: np.ndarray   # (h, w) valid samples

    @classmethod
    def empty(cls, w: int, h: int) -> "TileState":
        return cls(np.zeros((h, w, 3)), np.zeros((h, w, 3)), np.zeros((h, w, 3)),
                   np.zeros((h, w), dtype=np.int64))

    def copy(self) -> "TileState":
        return TileState(self.sum_a.copy(), self.sum_b.copy(), self.sum_sq.copy(), self.count.copy())


@dataclass
class TileResult:
    rect: Rect
    sample_start: int
    sample_count: int
    state: TileState
    rays: int
    invalid: int
    #: (x, y, sample index) of the first invalid samples, for replay.
    invalid_samples: list[tuple[int, int, int]] = field(default_factory=list)
    seconds: float = 0.0


def render_tile(scene: CompiledScene, x0: int, y0: int, w: int, h: int, sample_start: int,
                sample_count: int, start: TileState | None = None) -> TileResult:
    """Render samples [sample_start, sample_start + sample_count) of the rectangle, continuing
    start (the rectangle's sums after samples [0, sample_start)); start None means no samples."""
    if not (0 <= x0 and 0 <= y0 and w >= 1 and h >= 1 and x0 + w <= scene.width
            and y0 + h <= scene.height):
        raise ValueError(f"tile ({x0}, {y0}, {w}x{h}) does not lie inside the "
                         f"{scene.width}x{scene.height} image")
    if sample_start < 0 or sample_count < 0:
        raise ValueError("sample_start and sample_count: must be >= 0")
    if start is None:
        if sample_start != 0:
            raise ValueError("start: the sums of samples [0, sample_start) are needed to continue")
        start = TileState.empty(w, h)
    state = start.copy()
    records = np.zeros((C.INVALID_RECORDS_PER_TILE, 3), dtype=np.int64)
    kernel = tile_kernel(scene.features)
    t0 = time.perf_counter()
    rays, invalid = kernel(scene.fparams, scene.iparams, scene.geometry, scene.materials,
                           x0, y0, w, h, sample_start, sample_count,
                           state.sum_a, state.sum_b, state.sum_sq, state.count, records)
    seconds = time.perf_counter() - t0
    kept = [tuple(int(v) for v in r) for r in records[:min(invalid, len(records))]]
    return TileResult(Rect(x0, y0, w, h), sample_start, sample_count, state, int(rays),
                      int(invalid), kept, seconds)


def warm_up(scene: CompiledScene) -> float:
    """Load (or compile) the scene's kernel and run it on one sample; returns seconds taken.
    Afterwards the kernel is in the disk cache: specialise.kernel_ready says so to every
    process (workers.compiler skips its compile processes then)."""
    t0 = time.perf_counter()
    render_tile(scene, 0, 0, 1, 1, 0, 1)
    mark_ready(scene.features)
    return time.perf_counter() - t0
