"""How finely a scene's passes are cut into tasks, so no task holds a core for long.

A heavy scene (paths of thousands of segments) makes one 64x64 tile of one sample per pixel a
task of several core-seconds; while it runs, its core serves nobody else, and a pass cannot land
until its slowest tile is back. So before rendering, a job probes its scene: one fixed render of
PROBE_SIDE x PROBE_SIDE pixels at the image's centre, one sample each, on the pool. It counts
the rays those samples traced (rays, not seconds: the count is a function of the scene and its
seed alone), and from rays per sample the split follows: the largest tile side and the largest
spp per pass that keep a task at or below max_rays (the service's task_max_rays setting). The
tiles and passes are then a function of the scene, never of timing, so the image is the same
bits for any number of workers (and the split of an ordinary scene is no split at all: its
tiles and passes stay as asked).

max_rays's default (service/config.py) is about a core-second of rays on the machines paintfarm was
measured on (docs/performance.md); a faster core makes tasks shorter, never longer.
"""
from __future__ import annotations

import math
import threading
from concurrent.futures import wait
from dataclasses import dataclass

from tracer import CompiledScene, Rect
from tracer import constants as C

from .passes import CANCEL_POLL_S
from .task import TileTask

#: The probe renders a square of this many pixels a side (or the whole image, if smaller) at the
#: image's centre, one sample per pixel.
PROBE_SIDE = 16
#: A split tile's side is a multiple of adaptive sampling's block (tracer.tiles.block_grid cuts
#: blocks inside a tile, and finer blocks bias a firefly-heavy pixel's mean: tracer.constants),
#: unless one such square of one sample is already too much; then any side from 1 up, and the
#: blocks are the tiles.
SPLIT_TILE_QUANTUM = C.ADAPTIVE_BLOCK_SIZE


@dataclass(frozen=True)
class Split:
    """The tile side and the most samples per pixel one pass gives a tile (None: as asked)."""
    tile_size: int
    pass_spp_cap: int | None
    rays_per_sample: float
    #: CPU time the probe took (a job counts it among its core-seconds), and that per sample in
    #: microseconds: the fair share's estimate of the scene's work (scheduling only, never bits).
    probe_cpu_seconds: float = 0.0
    cpu_us_per_sample: float | None = None


def probe_task(scene: CompiledScene, job_id: str = "") -> TileTask:
    """The fixed probe render of a scene: the centre square, sample 0 of each pixel."""
    w, h = min(PROBE_SIDE, scene.width), min(PROBE_SIDE, scene.height)
    rect = Rect((scene.width - w) // 2, (scene.height - h) // 2, w, h)
    return TileTask(scene, rect, 0, 1, None, job_id)


def plan_split(rays_per_sample: float, width: int, height: int, tile_size: int,
               largest_pass_spp: int, max_rays: int) -> Split:
    """The split for a width x height image tracing rays_per_sample rays per sample, asked to
    render in tiles of tile_size and passes of at most largest_pass_spp, into tasks of at most
    max_rays."""
    rps = max(rays_per_sample, 1.0)
    pixels = max_rays / rps               # pixels a one-sample task may hold
    side = tile_size
    if min(side, width) * min(side, height) > pixels:
        side = int(math.isqrt(int(pixels)))
        if side >= SPLIT_TILE_QUANTUM:
            side -= side % SPLIT_TILE_QUANTUM
        side = max(1, side)
    tile_pixels = min(side, width) * min(side, height)
    cap = int(max_rays // (tile_pixels * rps))
    return Split(side, max(1, cap) if cap < largest_pass_spp else None, rps)


def probe_split(backend, scene: CompiledScene, tile_size: int, largest_pass_spp: int,
                max_rays: int, *, priority: int = 0, fairness: int = 0, share: str = "", job_id: str = "",
                cancel: threading.Event | None = None) -> Split | None:
    """Run the probe on the pool (waiting for it) and plan the split from its rays; None once
    cancel is set first (a stopping service's workers may never answer: the first task of a
    fresh worker waits for its imports and kernel load)."""
    task = probe_task(scene, job_id)
    future = backend.submit(task, priority=priority, fairness=fairness, share=share)
    while not wait([future], timeout=CANCEL_POLL_S).done:
        if cancel is not None and cancel.is_set():
            future.cancel()
            return None
    result = future.result()
    split = plan_split(result.rays / (task.rect.w * task.rect.h), scene.width, scene.height,
                       tile_size, largest_pass_spp, max_rays)
    pixels = task.rect.w * task.rect.h
    return Split(split.tile_size, split.pass_spp_cap, split.rays_per_sample, result.cpu_seconds,
                 1e6 * result.cpu_seconds / pixels)
