"""Adaptive sampling: how many samples per pixel each block gets in the next pass.

The blocks are the units the pass engine allocates over (tracer.tiles.block_grid inside each
tile). The image's relMSE is sum_i v_i / N_i over blocks i, where v_i is the block's per-sample
relative variance (summed over its pixels) and N_i its samples per pixel; a block costs c_i rays
per sample per pixel x its pixel count. At fixed cost sum_i C_i N_i (C_i = its rays per spp)
the error is least at N_i proportional to sqrt(v_i / C_i) (a Lagrange multiplier). Each pass
spends the budget a uniform pass of n spp would (n x sum_i C_i rays, up to rounding) moving the
cumulative counts towards that target, with a floor per block (constants.ADAPTIVE_FLOOR_FRACTION).

Determinism: a plan (the weights sqrt(v_i / C_i) and costs C_i) is read from the film at a fixed
point (after pass k - 2 landed, for pass k: what the pipelined pass engine guarantees has landed
when pass k opens), and the integer allocation is a pure function of the plan, the blocks' sample
counts and n. Costs are the kernel's ray counts, never wall time.
"""
from __future__ import annotations

import numpy as np

from . import constants as C
from .film import Film, robust_mean
from .tiles import Rect


def read_plan(film: Film, tiles: list[Rect], independent_samples: bool) -> np.ndarray | None:
    """The allocation basis from the film as it is now: rows (x0, y0, w, h, weight, cost) per
    rectangle of tiles (the blocks), or None (uniform) while some pixel has fewer than
    ADAPTIVE_MIN_SPP samples."""
    if int(film.taken.min()) < C.ADAPTIVE_MIN_SPP:
        return None
    stand_in = robust_mean(film.image())
    rel = film.variance_of_mean(independent_samples) / (stand_in * stand_in + C.RELMSE_EPSILON)
    rel = rel.sum(axis=2)  # the three channels of a pixel share its samples
    finite = np.isfinite(rel)
    # A pixel without a variance estimate (all its samples invalid) weighs as the worst pixel.
    rel = np.where(finite, rel, rel[finite].max() if finite.any() else 1.0)
    per_sample = rel * film.taken  # Var[mean] x N: the per-sample variance
    rows = np.empty((len(tiles), 6))
    for i, r in enumerate(tiles):
        ys, xs = slice(r.y0, r.y0 + r.h), slice(r.x0, r.x0 + r.w)
        v = float(per_sample[ys, xs].sum())
        cost = float(film.ray_cost[ys, xs].sum())
        if not cost > 0:  # not rendered with a ray count yet (an old film): one ray a pixel
            cost = float(r.w * r.h)
        rows[i] = (r.x0, r.y0, r.w, r.h, np.sqrt(v / cost), cost)
    return rows


def plan_matches(plan: np.ndarray | None, tiles: list[Rect]) -> bool:
    return plan is not None and len(plan) == len(tiles) and all(
        tuple(int(v) for v in row[:4]) == (r.x0, r.y0, r.w, r.h) for row, r in zip(plan, tiles))


def allocate(plan: np.ndarray | None, counts: list[int], n: int) -> list[int]:
    """Samples per pixel of each block in the next pass: n each without a plan; otherwise the
    floor, plus the rest of a uniform n-spp pass's cost shared in proportion to how far each
    block's cumulative count (counts, before this pass) lies below its target."""
    if plan is None or n <= 0:
        return [n] * len(counts)
    weight, cost = plan[:, 4], plan[:, 5]
    have = np.asarray(counts, dtype=np.float64)
    floor = max(1, int(np.ceil(C.ADAPTIVE_FLOOR_FRACTION * n)))
    budget = n * cost.sum()
    total_weight = float((cost * weight).sum())
    if not total_weight > 0:  # no variance anywhere (a constant image): nothing to steer by
        return [n] * len(counts)
    # Cumulative targets N_i = lam * weight_i, spending everything spent so far plus this pass.
    lam = ((cost * have).sum() + budget) / total_weight
    deficit = np.maximum(lam * weight - have - floor, 0.0)
    rest = budget - floor * cost.sum()
    need = float((cost * deficit).sum())
    if rest <= 0 or not need > 0:
        return [n] * len(counts) if not need > 0 else [floor] * len(counts)
    extra = np.floor(deficit * (rest / need) + 0.5)
    return [floor + int(e) for e in extra]
