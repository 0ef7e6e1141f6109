"""Progressive passes over tiles, pipelined: the one pass engine behind the service, the CLI and
the convergence benchmark.

A tile starts its next pass as soon as its own previous pass is back (it continues that
result's sums), so the pool never idles at a pass boundary waiting for the slowest tile. Passes
still land whole and in order, and a tile runs at most one pass ahead of the last one landed,
so little work is lost when a stopping rule ends the render.

Adaptive sampling (tracer.adaptive) gives each block of each tile (tracer.tiles.block_grid) its
own spp in a pass; each block's sample range continues from its own count. The allocation of pass k reads the film after pass k - 2
landed: that much has always landed when pass k opens (a tile chains into pass k only once pass
k - 2 is in the film), while whether pass k - 1 has landed by then depends on timing. The plan of
the next pass rides with the film (Film.plan), so a resumed render allocates as an unbroken one.
"""
from __future__ import annotations

import itertools
import threading
import time
from dataclasses import replace
from concurrent.futures import FIRST_COMPLETED, wait
from typing import Callable, Iterable

from tracer import CompiledScene, Film, Rect, TileResult
from tracer import constants as C
from tracer.tiles import block_grid
from tracer.adaptive import allocate, plan_matches, read_plan

from .task import TileTask

#: How often a render waiting on its tiles looks at its cancel event (seconds): a cancel, and a
#: stopping service's wait for its running jobs, take at most this long to be noticed.
CANCEL_POLL_S = 0.05


def run_passes(backend, scene: CompiledScene, tiles: list[Rect], film: Film,
               next_pass_spp: Callable[[int], int],
               land: Callable[[Iterable[TileResult], int, float], bool], *,
               cancel: threading.Event | None = None,
               progress: Callable[[int, int, int], None] | None = None,
               priority: int = 0, fairness: Callable[[], int] | None = None,
               on_result: Callable[[TileResult], None] | None = None, job_id: str = "",
               share: str = "", adaptive: bool = False,
               independent_samples: bool = False,
               block_size: int = C.ADAPTIVE_BLOCK_SIZE,
               work_per_sample: float | None = None) -> bool:
    """Render passes continuing film (each tile from its own film.taken samples).

    next_pass_spp(spp_so_far) gives the next pass's spp (0: no more passes); it is asked when a
    pass opens, before the previous one has landed. land(results, spp, seconds) must put one
    whole pass into the film; True stops the render. progress(tiles_done, tiles_total, spp) is
    called as tiles of the oldest open pass come back, on_result(result) for every tile result.
    share names the render's owner for the backend's fair share across owners.
    adaptive: allocate each pass's samples over the tiles' blocks (tracer.adaptive), estimating the
    variance as Film.variance_of_mean(independent_samples) does, in blocks of block_size pixels
    square; off, every tile gets the pass's spp. work_per_sample (workers.split's probe, CPU
    microseconds a sample): each task's work for the fair share is its pixels x samples x
    that, so a heavy render's tasks weigh what they cost (scheduling only, never the bits).
    Returns True if cancel ended the render.
    """
    fairness = fairness or itertools.count().__next__
    cancel = cancel or threading.Event()
    first_spp = film.spp_done
    # The units samples are allocated over: each tile's blocks (adaptive) or the tiles.
    blocks = [block_grid(r, block_size) if adaptive else [r] for r in tiles]
    units = [b for bs in blocks for b in bs]
    first_unit = list(itertools.accumulate((len(bs) for bs in blocks), initial=0))
    base = [_unit_taken(film, u) for u in units]
    sizes: list[int] = []      # nominal spp of each open or landed pass
    starts: list[list[int]] = []  # first sample index of each unit, per pass
    counts: list[list[int]] = []  # samples per pixel of each unit, per pass
    # Allocation basis of each pass (None: uniform): the film's for its next pass, then read
    # from the film as it is now (after the pass before the next) for the one after.
    plans = {0: film.plan if adaptive and plan_matches(film.plan, units) else None,
             1: read_plan(film, units, independent_samples) if adaptive else None}
    staged: list[dict] = []    # results of each pass, by tile index
    parked: dict[int, TileResult] = {}  # tiles two passes ahead of the film, waiting to chain
    futures: dict = {}

    def open_pass() -> bool:
        n = next_pass_spp(first_spp + sum(sizes))
        if n <= 0:
            return False
        k = len(sizes)
        start = base if k == 0 else [s + c for s, c in zip(starts[k - 1], counts[k - 1])]
        sizes.append(n)
        starts.append(start)
        counts.append(allocate(plans[k], start, n))
        staged.append({})
        return True

    def submit(j: int, i: int, state) -> None:
        part = slice(first_unit[i], first_unit[i + 1])
        ranges = tuple(zip(starts[j][part], counts[j][part]))
        r = tiles[i]
        if len(set(ranges)) == 1:  # one range for the whole tile: one kernel call
            n_mean = ranges[0][1]
            task = TileTask(scene, r, *ranges[0], state, job_id)
        else:
            n_mean = -(-sum(n for _, n in ranges) // len(ranges))
            task = TileTask(scene, r, min(s for s, _ in ranges), n_mean, state, job_id,
                            tuple((u.x0, u.y0, u.w, u.h, s, n)
                                  for u, (s, n) in zip(units[part], ranges)))
        if work_per_sample is not None:
            task = replace(task, cost=r.w * r.h * n_mean * work_per_sample)
        futures[backend.submit(task, priority=priority, fairness=fairness(), share=share)] = (j, i)

    if not open_pass():
        return False
    for i, rect in enumerate(tiles):
        submit(0, i, film.tile_state(rect) if any(base[first_unit[i]:first_unit[i + 1]]) else None)
    landed = 0
    last_land = time.perf_counter()
    try:
        while futures and not cancel.is_set():
            if progress:
                progress(len(staged[landed]), len(tiles), sizes[landed])
            done, _ = wait(list(futures), timeout=CANCEL_POLL_S, return_when=FIRST_COMPLETED)
            for f in done:
                j, i = futures.pop(f)
                result = f.result()
                staged[j][i] = result
                if on_result:
                    on_result(result)
                if j > landed:
                    parked[i] = result  # chains once pass `landed` is in the film
                elif j + 1 < len(sizes) or open_pass():
                    submit(j + 1, i, result.state)
            while landed < len(staged) and len(staged[landed]) == len(tiles):
                now = time.perf_counter()
                film.plan = plans[landed + 1]  # saved with the film this landing makes
                if land(staged[landed].values(), sizes[landed], now - last_land):
                    return False
                plans[landed + 2] = read_plan(film, units, independent_samples) if adaptive else None
                staged[landed] = {}
                last_land = now
                landed += 1
                for i, result in parked.items():
                    if landed + 1 < len(sizes) or open_pass():
                        submit(landed + 1, i, result.state)
                parked.clear()
    finally:
        for f in futures:
            f.cancel()
    return cancel.is_set()


def _unit_taken(film: Film, rect: Rect) -> int:
    """Samples the film's pixels in rect have taken: one count, or the tiles do not match it."""
    taken = film.taken[rect.y0:rect.y0 + rect.h, rect.x0:rect.x0 + rect.w]
    first = int(taken.flat[0])
    if not (taken == first).all():
        raise ValueError(f"tiles: the film's pixels in block ({rect.x0}, {rect.y0}) took different "
                         "sample counts; continue an adaptive render with the tiles it began with")
    return first
