"""Kernel speed, A against B, alternately in one run: samples/s of the tile kernel alone.

    python bench/kernel_ab.py A B [--scene smallpaint.json] [--spp 16] [--size 128x128]
        [--sampler sobol] [--integrator nee] [--repeat 5]

A and B are each TREE[:SAMPLER[:INTEGRATOR]]: a checkout of paintfarm (its tracer/ is
imported), optionally with the scene's sampler and integrator overridden for that side only. Every run is a fresh process that
loads (or compiles) the kernel, then times render_tile over the whole image as one tile, so only
the kernel is measured: no worker pool, no per-tile Python. Samples/s are per second of the
rendering thread's CPU time, not wall time: on a shared machine the wall clock also counts the
time other processes held the core. Runs alternate A, B, A, B, ... and
the median of each side and the ratio B / A are printed. The images of both sides are compared
too: "bits: identical" means B computes the same numbers as A.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

CHILD = r"""
import json, sys, time, hashlib
import numpy as np
from tracer import compile_scene, load_scene, parse_scene, scene_path
from tracer.tiles import render_tile, warm_up
name, spp, w, h, sampler, integrator = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5], sys.argv[6]
data = load_scene(name).model_dump(mode="json")
r = data["render"]
r["spp"], r["width"], r["height"] = spp, w, h
if sampler != "-":
    r["sampler"] = sampler
if integrator != "-":
    r["integrator"] = integrator
scene = compile_scene(parse_scene(data, base_dir=scene_path(name).resolve().parent))
warm_up(scene)
t0, c0 = time.perf_counter(), time.thread_time()
res = render_tile(scene, 0, 0, w, h, 0, spp)
wall, s = time.perf_counter() - t0, time.thread_time() - c0
st = res.state
digest = hashlib.sha256(b"".join(a.tobytes() for a in (st.sum_a, st.sum_b, st.sum_sq, st.count))).hexdigest()
print(json.dumps({"seconds": s, "wall_s": wall, "samples_per_s": w * h * spp / s, "rays_per_sample": res.rays / (w * h * spp), "digest": digest}))
"""


def run(side: str, args) -> dict:
    w, h = args.size.split("x")
    tree, sampler, integrator = (side.split(":") + [args.sampler, args.integrator])[:3]
    out = subprocess.run([sys.executable, "-c", CHILD, args.scene, str(args.spp), w, h,
                          sampler, integrator], cwd=tree, capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--scene", default="smallpaint.json")
    p.add_argument("--spp", type=int, default=16)
    p.add_argument("--size", default="128x128")
    p.add_argument("--sampler", default="-", help="override render.sampler (- keeps the scene's)")
    p.add_argument("--integrator", default="-", help="override render.integrator")
    p.add_argument("--repeat", type=int, default=5)
    args = p.parse_args()
    run(args.a, args), run(args.b, args)  # compile both (or load them from the disk cache)
    sa, sb, digests = [], [], set()
    for _ in range(args.repeat):
        ra, rb = run(args.a, args), run(args.b, args)
        sa.append(ra["samples_per_s"])
        sb.append(rb["samples_per_s"])
        digests.add((ra["digest"], rb["digest"]))
    ma, mb = statistics.median(sa), statistics.median(sb)
    same = all(da == db for da, db in digests)
    print(f"A {args.a}: {ma:,.0f} samples/s  (runs: {', '.join(f'{v:,.0f}' for v in sa)})")
    print(f"B {args.b}: {mb:,.0f} samples/s  (runs: {', '.join(f'{v:,.0f}' for v in sb)})")
    print(f"B/A = {mb / ma:.3f}   rays/sample A {ra['rays_per_sample']:.3f} B {rb['rays_per_sample']:.3f}"
          f"   bits: {'identical' if same else 'DIFFERENT'}")


if __name__ == "__main__":
    main()
