"""Adaptive against uniform sampling at equal cost (issue 10, part 2): relMSE against the Mitsuba
reference, render seconds, relMSE x s and their ratio, per scene, side by side in one run.

    [SHARED=../shared] .venv/bin/python bench/adaptive_bench.py [--spp 128] [--seeds 1] [--workers 2]

Each scene renders with paintfarm's default twice per seed, uniform and adaptive (what a job with a
time limit gets), through the same pass engine (1, 2, 4, ... spp passes up to --spp: both spend
the same rays), on a worker pool. Kernels compile first; the measuring runs under the bench lock
(/tmp/paintfarm-bench.lock). Scenes: the room and cornell_quad (../shared/refs, Mitsuba 3 at
16384 spp), and the built-in caustic scene (bench/refs/caustic_256: Mitsuba 3, 4096 spp, rendered
by ../shared/bench/mitsuba_ref.py tracer/scenes/caustic.json bench/refs/caustic_256 --spp 2048).
"""
import argparse
import fcntl
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from service.jobs.convergence import run  # noqa: E402
from tracer import compile_scene, load_scene, warm_up  # noqa: E402

SHARED = Path(os.environ.get("SHARED", ROOT.parent / "shared"))  # as bench/vs_mitsuba.sh
SCENES = [  # (name, scene, reference prefix)
    ("room", str(SHARED / "scenes" / "smallpaint.json"), SHARED / "refs" / "smallpaint_256"),
    ("cornell_quad", str(SHARED / "scenes" / "cornell_quad.json"), SHARED / "refs" / "cornell_quad_256"),
    ("caustic", str(ROOT / "tracer" / "scenes" / "caustic.json"), ROOT / "bench" / "refs" / "caustic_256"),
]
LOCK = "/tmp/paintfarm-bench.lock"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=128)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tile-size", type=int, default=32)
    args = ap.parse_args()
    for _, path, _ in SCENES:  # compile outside the lock
        warm_up(compile_scene(load_scene(path)))
    rows = []
    with open(LOCK, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        for name, path, ref in SCENES:
            configs = []
            for seed in range(args.seeds):
                configs += [(f"{name} uniform seed {seed}", None, {"seed": seed}),
                            (f"{name} adaptive seed {seed}", None, {"seed": seed}, {"adaptive": True})]
            curves = run(path, f"{ref}.npy", f"{ref}.var.npy", args.workers, 1e9, args.tile_size,
                         args.spp, configs)
            finals = np.array([c.final for c in curves])  # seconds, spp, relmse, estimate
            uni, ada = finals[0::2], finals[1::2]
            rows.append((name, uni[:, 0].mean(), uni[:, 2].mean(), ada[:, 0].mean(), ada[:, 2].mean(),
                         (ada[:, 3] / ada[:, 2]).mean()))
    print(f"\n{args.spp} spp, {args.seeds} seed(s), {args.workers} workers, tiles {args.tile_size}; "
          "means over seeds")
    print("| scene | uniform s | uniform relMSE | uniform relMSE x s | adaptive s | adaptive relMSE "
          "| adaptive relMSE x s | ratio relMSE (equal rays) | ratio relMSE x s | adaptive estimate / true |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, us, ue, as_, ae, honest in rows:
        print(f"| {name} | {us:.2f} | {ue:.4g} | {ue * us:.4g} | {as_:.2f} | {ae:.4g} | {ae * as_:.4g} "
              f"| {ae / ue:.2f} | {ae * as_ / (ue * us):.2f} | {honest:.2f} |")


if __name__ == "__main__":
    main()
