"""How to choose `paintfarm batch --pass-flip`: the FLIP that noise alone gives at the batch's spp.

Renders SCENE at the batch's size and spp once per seed (`paintfarm render`), then prints the FLIP
(and relMSE, PSNR) of every pair of seeds and, with --reference, of each render against the
reference. A correct submission differs from the reference by noise only, so a threshold a
little above these figures passes every correct scene and fails visibly different ones.

    python bench/flip_threshold.py smallpaint.json --spp 64 --size 256x256 \
        [--seeds 1 2 3] [--reference ../shared/refs/smallpaint_256.exr] [--workers 2]
"""
from __future__ import annotations

import argparse
import itertools
import subprocess
import sys
import tempfile
from pathlib import Path

from service.course.grading import grade, load_reference
from tracer import read_image


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("scene")
    parser.add_argument("--spp", type=int, required=True)
    parser.add_argument("--size", default=None, help="WxH, as the batch's --size")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--reference", default=None, help="REF.exr, the batch's --reference")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    paintfarm = Path(sys.executable).with_name("paintfarm")
    images = {}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            out = Path(tmp) / f"seed{seed}.exr"
            cmd = [str(paintfarm), "render", args.scene, "-o", str(out), "--spp", str(args.spp),
                   "--seed", str(seed), "--workers", str(args.workers), "--quiet"]
            if args.size:
                cmd += ["--size", args.size]
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            images[seed] = read_image(out)[:, :, :3]
    print(f"{args.scene}, {args.spp} spp{', ' + args.size if args.size else ''}")
    print(f"{'pair':>22}  {'FLIP':>7}  {'relMSE':>9}  {'PSNR dB':>7}")
    flips = []
    for a, b in itertools.combinations(args.seeds, 2):
        g = grade(images[a], images[b])
        flips.append(g.flip)
        print(f"{f'seed {a} vs seed {b}':>22}  {g.flip:7.4f}  {g.relmse:9.3g}  {g.psnr:7.2f}")
    if args.reference:
        reference = load_reference(args.reference)
        for seed in args.seeds:
            g = grade(images[seed], reference)
            flips.append(g.flip)
            print(f"{f'seed {seed} vs reference':>22}  {g.flip:7.4f}  {g.relmse:9.3g}  {g.psnr:7.2f}"
                  + (f"  ({g.note})" if g.note else ""))
    print(f"largest FLIP from noise alone: {max(flips):.4f}")


if __name__ == "__main__":
    main()
