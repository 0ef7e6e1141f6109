"""What compiling a feature flag into a scene's kernel costs a scene that does not use it: the
scene rendered with its own variant and with the flags turned on, alternating, samples/s of
each, and whether the two give the same bits.

    .venv/bin/python bench/flag_cost.py smallpaint.json conductor,rough_glass,checkerboard,images
    .venv/bin/python bench/flag_cost.py ../shared/scenes/cornell_quad.json spheres,mirror,glass
    .venv/bin/python bench/flag_cost.py smallpaint.json universal    # against the universal kernel

SCENE: a built-in name or a path. FLAGS: tracer.compile.Features field names of material
flags (the others are read at run time only by the universal kernel), or `universal`: the
universal kernel (tracer.specialise.UNIVERSAL) against the scene's own. The variants
compile on first use (tens of seconds each); the figures are of the second and later renders.
Every variant here has tracer.specialise.ALWAYS_COMPILED on, so FLAGS among those change
nothing; the figures behind ALWAYS_COMPILED were measured at 0a439f3, before it, with this
script's kernel_features replaced by the identity (docs/performance.md).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tracer import compile_scene, parse_scene, scene_path  # noqa: E402
from tracer.specialise import UNIVERSAL, kernel_features  # noqa: E402
from tracer.tiles import render_tile  # noqa: E402


def _scene(name: str, width: int, height: int, spp: int):
    path = scene_path(name)
    data = json.loads(path.read_text())
    data.setdefault("render", {}).update(width=width, height=height, spp=spp)
    return compile_scene(parse_scene(data, base_dir=path.parent))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene")
    ap.add_argument("flags", help="comma-separated Features fields to turn on")
    ap.add_argument("--size", default="128x96")
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    width, height = map(int, args.size.split("x"))
    own = _scene(args.scene, width, height, args.spp)
    if args.flags == UNIVERSAL:
        more, variant = own, UNIVERSAL
    else:
        more, variant = dataclasses.replace(own, features=dataclasses.replace(
            own.features, **{f: True for f in args.flags.split(",")})), None
    print(f"{args.scene}: own variant {kernel_features(own.features).tag()}, "
          f"with the flags {variant or kernel_features(more.features).tag()}")
    runs = (("own", own, own.features), ("flags on", more, variant or more.features))
    images = {}
    for label, scene, v in runs:  # compile (or load) both first
        images[label] = render_tile(scene, 0, 0, width, height, 0, args.spp, variant=v).state
    same = all(np.array_equal(getattr(images["own"], k), getattr(images["flags on"], k))
               for k in ("sum_a", "sum_b", "sum_sq", "count"))
    print(f"same bits: {same}")
    for rep in range(args.repeat):
        for label, scene, v in runs:
            t0 = time.perf_counter()
            render_tile(scene, 0, 0, width, height, 0, args.spp, variant=v)
            rate = width * height * args.spp / (time.perf_counter() - t0)
            print(f"  run {rep}: {label:8s} {rate / 1e3:7.0f} ksamples/s")


if __name__ == "__main__":
    main()
