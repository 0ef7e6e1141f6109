"""The sky against Mitsuba 3, and what importance sampling the map buys (issue 18).

  python bench/env_accuracy.py SCENE.json REF_PREFIX [--spp 1024] [--is-spp 64]

SCENE: the project's scene (a copy of ../shared/scenes/textures_env_dof.json with its image
textures replaced by constant albedo, rendered by ../shared/bench/mitsuba_ref.py at the same
size to REF_PREFIX.npy / .var.npy). Prints: the image means and their ratio, the 4x4 block
z-scores (box filter both), and relMSE against the reference at --is-spp with the map sampled
in NEE (MIS) against the map found by BSDF sampling only (the same seed otherwise), with the
reference's own noise subtracted. Renders in this process (one core)."""
import argparse
import time

import numpy as np

from tracer import Film, compile_scene, load_scene, render_tile
from tracer import constants as C
from tracer.scene import Sampler


def render(compiled, spp):
    film = Film(compiled.width, compiled.height)
    t = time.perf_counter()
    film.store(render_tile(compiled, 0, 0, compiled.width, compiled.height, 0, spp))
    return film, time.perf_counter() - t


def relmse(img, ref, ref_var):
    return float(np.mean(((img - ref) ** 2 - ref_var) / (ref ** 2 + C.RELMSE_EPSILON)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("ref")
    ap.add_argument("--spp", type=int, default=1024)
    ap.add_argument("--is-spp", type=int, default=64)
    ap.add_argument("--seeds", type=int, default=2)
    a = ap.parse_args()
    ref = np.load(a.ref + ".npy").astype(np.float64)
    ref_var = np.load(a.ref + ".var.npy").astype(np.float64)
    scene = load_scene(a.scene)
    scene = scene.model_copy(update={"render": scene.render.model_copy(update={"sampler": Sampler.random})})
    compiled = compile_scene(scene)
    film, secs = render(compiled, a.spp)
    img, var = film.image(), film.variance_of_mean(True)
    print(f"ours {a.spp} spp in {secs:.1f} s; mean {img.mean(axis=(0, 1))}, Mitsuba "
          f"{ref.mean(axis=(0, 1))}, ratio {img.mean(axis=(0, 1)) / ref.mean(axis=(0, 1))}")
    h, w = img.shape[:2]
    bh, bw = h // 4, w // 4
    zs = []
    for by in range(4):
        for bx in range(4):
            blk = (slice(by * bh, by * bh + bh), slice(bx * bw, bx * bw + bw))
            n = bh * bw
            for c in range(3):
                z = (img[blk][..., c].mean() - ref[blk][..., c].mean()) / np.sqrt(
                    (var[blk][..., c].sum() + ref_var[blk][..., c].sum()) / n ** 2)
                zs.append(z)
    zs = np.array(zs)
    print(f"4x4 blocks x 3 channels: |z| max {np.abs(zs).max():.2f}, rms {np.sqrt((zs ** 2).mean()):.2f}")
    for label, sample in (("map sampled (NEE + MIS)", True), ("BSDF sampling only", False)):
        errs = []
        for seed in range(a.seeds):
            sc = scene.model_copy(update={"render": scene.render.model_copy(update={"seed": 100 + seed})})
            f, secs = render(compile_scene(sc, sample_environment=sample), a.is_spp)
            errs.append(relmse(f.image(), ref, ref_var))
        print(f"{label}: relMSE at {a.is_spp} spp {np.mean(errs):.4g} (seeds {a.seeds}; last "
              f"{secs:.1f} s)")


if __name__ == "__main__":
    main()
