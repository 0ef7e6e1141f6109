"""Render a scene in one process and compare it with a Mitsuba reference from
/work/shared/bench/mitsuba_ref.py: per-channel mean ratio and 4x4-block z-scores.

    python bench/materials_check.py SCENE.json REF_PREFIX [--size WxH] [--spp N] [--out PREFIX]

REF_PREFIX.npy / REF_PREFIX.var.npy are the reference image and its variance of the mean. Our
variance is the film's two-halves estimate (the scene's sampler is Sobol' by default). A block's
z adds a float32 rounding floor (1e-6 of the reference) so constant regions (a light seen
directly) do not divide by zero.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from tests.helpers import render
from tracer import load_scene, parse_scene

BLOCK = 4


def blocks(a):
    h, w = a.shape[0] // BLOCK * BLOCK, a.shape[1] // BLOCK * BLOCK
    return a[:h, :w].reshape(h // BLOCK, BLOCK, w // BLOCK, BLOCK, -1).mean(axis=(1, 3))


def compare(ours, ours_var, ref, ref_var) -> dict:
    z = (blocks(ours) - blocks(ref)) / np.sqrt(
        (blocks(ours_var) + blocks(ref_var)) / BLOCK ** 2 + (1e-6 * blocks(ref)) ** 2 + 1e-30)
    return {"mean_ratio": (ours.mean(axis=(0, 1)) / ref.mean(axis=(0, 1))).round(5).tolist(),
            "blocks_abs_z_gt_4": float(np.mean(np.abs(z) > 4)), "z_mean": float(z.mean()),
            "z_std": float(z.std()), "z_max_abs": float(np.abs(z).max())}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene"), ap.add_argument("ref")
    ap.add_argument("--size"), ap.add_argument("--spp", type=int), ap.add_argument("--out")
    args = ap.parse_args()
    d = load_scene(args.scene).model_dump(mode="json", exclude_none=True)
    if args.size:
        d["render"]["width"], d["render"]["height"] = map(int, args.size.split("x"))
    if args.spp:
        d["render"]["spp"] = args.spp
    scene = parse_scene(d, base_dir=Path(args.scene).resolve().parent)
    t = time.time()
    film = render(scene, tile_size=32)
    ours, ours_var = film.image(), film.variance_of_mean(scene.render.independent_samples)
    if args.out:
        np.save(args.out + ".npy", ours), np.save(args.out + ".var.npy", ours_var)
    ref, ref_var = np.load(args.ref + ".npy"), np.load(args.ref + ".var.npy")
    print({"seconds": round(time.time() - t, 1), "invalid": film.invalid, **compare(ours, ours_var, ref, ref_var)})


if __name__ == "__main__":
    main()
