"""Two renders of a scene (different seeds) against a Mitsuba reference: the image mean and a
4x4 grid of blocks, each block's z from the two seeds' per-pixel difference and the
reference's own variance.

    python bench/ref_compare.py OURS_SEED1.exr OURS_SEED2.exr REF_PREFIX

REF_PREFIX.npy / REF_PREFIX.var.npy: the reference and the variance of its mean per pixel
(../shared/bench/mitsuba_ref.py writes both).
"""
from __future__ import annotations

import sys

import numpy as np

from tracer import read_image

GRID = 4


def main(a_path: str, b_path: str, ref_prefix: str) -> None:
    a, b = (read_image(p)[..., :3].astype(np.float64) for p in (a_path, b_path))
    ref = np.load(ref_prefix + ".npy").astype(np.float64)
    ref_var = np.load(ref_prefix + ".var.npy").astype(np.float64)
    ours = 0.5 * (a + b)
    print("mean ratio (RGB)", np.round(ours.mean(axis=(0, 1)) / ref.mean(axis=(0, 1)), 4))
    h, w, _ = ref.shape
    z = np.zeros((GRID, GRID, 3))
    rel = np.zeros((GRID, GRID))
    for by in range(GRID):
        for bx in range(GRID):
            ys = slice(by * h // GRID, (by + 1) * h // GRID)
            xs = slice(bx * w // GRID, (bx + 1) * w // GRID)
            n = a[ys, xs].shape[0] * a[ys, xs].shape[1]
            # Var of the two-seed mean per pixel is (a - b)^2 / 4; of a block mean, that / n.
            var = (((a[ys, xs] - b[ys, xs]) ** 2) / 4).mean((0, 1)) / n + ref_var[ys, xs].mean((0, 1)) / n
            z[by, bx] = (ours[ys, xs].mean((0, 1)) - ref[ys, xs].mean((0, 1))) / np.sqrt(var + 1e-30)
            rel[by, bx] = ours[ys, xs].mean() / ref[ys, xs].mean() - 1
    np.set_printoptions(precision=4, suppress=True, linewidth=120)
    print(f"blocks: max |z| {np.abs(z).max():.2f}, rms z {np.sqrt((z ** 2).mean()):.2f}")
    print("relative difference per block:\n", rel)


if __name__ == "__main__":
    main(*sys.argv[1:4])
