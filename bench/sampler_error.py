"""Equal-spp error of the samplers (issue 10): the nested furnace, the glassy box, the room
against the Mitsuba reference, and kernel speed. Run from the repository root:
    flock /tmp/paintfarm-bench.lock .venv/bin/python bench/sampler_error.py
"""
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.helpers import render  # noqa: E402
from tests.tracer.test_convergence import REFS, room  # noqa: E402
from tests.tracer.test_sampler_error import glassy_box, nested_furnace  # noqa: E402
from tracer import compile_scene, relmse, render_tile  # noqa: E402

SAMPLERS = ("random", "halton", "sobol")


def main():
    print("nested furnace, 32x32, 64 spp: per-pixel standard deviation (mean over seeds 0-2)")
    for albedo in (0.5, 0.9, 0.99):
        row = []
        for s in SAMPLERS:
            imgs = [render(nested_furnace(albedo, sampler=s, seed=k)).image() for k in range(3)]
            row.append(f"{s} {np.mean([i.std() for i in imgs]):.3f} (mean {np.mean(imgs):.2f})")
        print(f"  albedo {albedo} (expect {1 / (1 - albedo):.0f}): " + ", ".join(row))

    images = {s: np.array([render(glassy_box(width=40, height=40, spp=32, sampler=s, seed=k)).image()
                           for k in range(4)]) for s in SAMPLERS}
    converged = np.mean([v.mean(0) for v in images.values()], axis=0)
    print("glassy box, 40x40, 32 spp, relMSE (variance over 4 seeds): " + ", ".join(
        f"{s} {np.mean(v.var(0, ddof=1) / (converged ** 2 + 0.01)):.4f}" for s, v in images.items()))

    ref = np.load(REFS / "smallpaint_256.npy").astype(np.float64)
    ref_var = np.load(REFS / "smallpaint_256.var.npy")
    for integrator, spp in (("nee", 16), ("nee", 64), ("path", 48)):
        row = []
        for s in SAMPLERS:
            errs = [relmse(render(room(width=256, height=256, spp=spp, sampler=s, integrator=integrator,
                                       seed=k)).image(), ref, ref_var) for k in range(2)]
            row.append(f"{s} {np.mean(errs):.4f}")
        print(f"room 256x256 {integrator} {spp} spp, relMSE (mean of seeds 0, 1): " + ", ".join(row))

    # Kernel speed: CPU time of this thread (robust to a busy machine), best of alternating runs.
    scenes = {s: compile_scene(room(width=64, height=64, spp=16, sampler=s)) for s in SAMPLERS}
    best = dict.fromkeys(SAMPLERS, float("inf"))
    for _ in range(15):
        for s in SAMPLERS:
            t = time.thread_time()
            render_tile(scenes[s], 0, 0, 64, 64, 0, 16)
            best[s] = min(best[s], time.thread_time() - t)
    print("room kernel speed relative to random (64x64, 16 spp, best of 15 alternating): " + ", ".join(
        f"{s} {best['random'] / best[s]:.2f}x" for s in SAMPLERS))


if __name__ == "__main__":
    main()
