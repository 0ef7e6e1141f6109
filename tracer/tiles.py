"""Tile rectangles, pass schedules, and rendering one tile.

A tile task is (rectangle, sample range, running sums). Each pixel's running sums continue in
sample order from where the previous pass stopped: float addition is not associative, so summing
each pass on its own and adding the passes would make the image depend on how the samples were
split into passes. Continuing the sums makes it bit-identical whatever the tile size, the pass
split, the worker count or the order in which tiles finish. An adaptive pass gives the blocks of
a tile (block_grid) sample ranges of their own; each block's sums continue in the same way.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import constants as C
from .compile import CompiledScene
from .embree import attach
from .specialise import first_run, kernel_features, mark_ready, rendering_variant, tile_kernel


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


def block_grid(rect: Rect, block_size: int = C.ADAPTIVE_BLOCK_SIZE) -> list[Rect]:
    """The blocks adaptive sampling allocates over inside a tile: row-major, block_size square
    (smaller at the tile's right and bottom edges), in image coordinates."""
    return [Rect(rect.x0 + b.x0, rect.y0 + b.y0, b.w, b.h)
            for b in tile_grid(rect.w, rect.h, block_size)]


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
    #: CPU time the rendering thread spent on the task (time.thread_time): what the task cost a
    #: core, unlike seconds (wall time), which grows when other processes share the core.
    cpu_seconds: float = 0.0
    #: (h, w) samples taken per pixel after this task, and rays per sample of each pixel's
    #: block in it (adaptive tasks give the blocks of a tile different sample ranges).
    taken: np.ndarray | None = None
    ray_cost: np.ndarray | None = None


def no_path_log() -> tuple[np.ndarray, np.ndarray]:
    """The tile kernel's path log and last radiance when it renders: a log of no rows (nothing
    written) and a scratch triple (tracer.replay passes real ones)."""
    return np.empty((0, C.PATH_LOG_FIELDS)), np.empty(3)


#: Variants this process has called once (render_tile's warm call).
_kernel_ran: set = set()


def render_tile(scene: CompiledScene, x0: int, y0: int, w: int, h: int, sample_start: int,
                sample_count: int, start: TileState | None = None,
                blocks: tuple[tuple[int, int, int, int, int, int], ...] | None = None,
                variant=None) -> TileResult:
    """Render samples [sample_start, sample_start + sample_count) of the rectangle, continuing
    start (the rectangle's sums after samples [0, sample_start)); start None means no samples.
    blocks: instead, (x0, y0, w, h, start, count) of blocks that tile the rectangle (image
    coordinates), each with its own sample range. variant: the kernel variant to render with
    (tracer.specialise; default rendering_variant's choice: every variant gives the same bits)."""
    if not (0 <= x0 and 0 <= y0 and w >= 1 and h >= 1 and x0 + w <= scene.width
            and y0 + h <= scene.height):
        raise ValueError(f"tile ({x0}, {y0}, {w}x{h}) does not lie inside the "
                         f"{scene.width}x{scene.height} image")
    rect = Rect(x0, y0, w, h)
    parts = [(rect, sample_start, sample_count)] if blocks is None else \
        [(Rect(bx, by, bw, bh), s, n) for bx, by, bw, bh, s, n in blocks]
    if blocks is not None and (sum(r.w * r.h for r, _, _ in parts) != w * h or any(
            r.x0 < x0 or r.y0 < y0 or r.x0 + r.w > x0 + w or r.y0 + r.h > y0 + h for r, _, _ in parts)):
        raise ValueError("blocks: must tile the rectangle")
    if any(s < 0 or n < 0 for _, s, n in parts):
        raise ValueError("sample_start and sample_count: must be >= 0")
    if start is None:
        if any(s != 0 for _, s, _ in parts):
            raise ValueError("start: the sums of samples [0, sample_start) are needed to continue")
        start = TileState.empty(w, h)
    state = start.copy()
    taken = np.empty((h, w), dtype=np.int64)
    ray_cost = np.zeros((h, w))
    variant = rendering_variant(scene.features) if variant is None else kernel_features(variant)
    kernel = tile_kernel(variant)
    geometry = attach(scene)  # this process's Embree scene, built once per scene key
    rays = invalid = 0
    kept: list[tuple[int, int, int]] = []
    if variant not in _kernel_ran:
        # A process's first call of a kernel loads it from the disk cache (or compiles it):
        # run that call on one scratch sample, outside the task's timings, so the task's
        # cpu_seconds is the render's alone (a budget of core-seconds counts it).
        scratch = TileState.empty(1, 1)
        with first_run(variant):
            kernel(scene.fparams, scene.iparams, geometry, scene.materials, x0, y0, 1, 1, 0, 1,
                   scratch.sum_a, scratch.sum_b, scratch.sum_sq, scratch.count,
                   np.zeros((C.INVALID_RECORDS_PER_TILE, 3), dtype=np.int64), *no_path_log())
        _kernel_ran.add(variant)
    t0, cpu0 = time.perf_counter(), time.thread_time()
    for r, s, n in parts:
        ys, xs = slice(r.y0 - y0, r.y0 - y0 + r.h), slice(r.x0 - x0, r.x0 - x0 + r.w)
        # The kernel takes contiguous arrays of the rectangle it renders: a block's are copies.
        sub = state if r == rect else TileState(*(np.ascontiguousarray(a[ys, xs]) for a in (
            state.sum_a, state.sum_b, state.sum_sq, state.count)))
        records = np.zeros((C.INVALID_RECORDS_PER_TILE, 3), dtype=np.int64)
        with first_run(variant):
            part_rays, part_invalid = kernel(scene.fparams, scene.iparams, geometry,
                                             scene.materials, r.x0, r.y0, r.w, r.h, s, n,
                                             sub.sum_a, sub.sum_b, sub.sum_sq, sub.count, records,
                                             *no_path_log())
        if sub is not state:
            state.sum_a[ys, xs], state.sum_b[ys, xs] = sub.sum_a, sub.sum_b
            state.sum_sq[ys, xs], state.count[ys, xs] = sub.sum_sq, sub.count
        rays += int(part_rays)
        invalid += int(part_invalid)
        room = C.INVALID_RECORDS_PER_TILE - len(kept)
        kept += [tuple(int(v) for v in q) for q in records[:max(0, min(part_invalid, room))]]
        taken[ys, xs] = s + n
        if n:
            ray_cost[ys, xs] = part_rays / (n * r.w * r.h)
    seconds, cpu_seconds = time.perf_counter() - t0, time.thread_time() - cpu0
    return TileResult(rect, sample_start, sample_count, state, rays, invalid, kept, seconds,
                      cpu_seconds, taken, ray_cost)


def warm_up(scene: CompiledScene, variant=None) -> float:
    """Load (or compile) the scene's own kernel variant (or variant: UNIVERSAL, which any scene
    runs) and run it on one sample; returns seconds taken. Afterwards the variant is in the disk
    cache: specialise.kernel_ready says so to every process (workers.compiler skips its compile
    processes then)."""
    variant = scene.features if variant is None else variant
    t0 = time.perf_counter()
    render_tile(scene, 0, 0, 1, 1, 0, 1, variant=variant)
    mark_ready(variant)
    return time.perf_counter() - t0
