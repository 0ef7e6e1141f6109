"""`paintfarm convergence`: error against run time, per configuration, on a worker pool.

Each configuration renders the scene progressively (1, 2, 4, ... spp) until a time budget; after
every pass we record the wall time spent rendering, and after the render, on a copy of that
pass's film, the true relMSE against the reference (less the reference's own variance, when
given) and the film's own estimate. relMSE x seconds is
constant for an unbiased renderer once it converges (error ~ 1/spp, time ~ spp): lower is better.
"""
from __future__ import annotations

import copy
import csv
import os
import platform
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tracer import (compile_scene, load_scene, parse_scene, pass_schedule, read_image, relmse,
                    warm_up)
from tracer import scene_path as scene_file_path
from workers import LocalPool
from workers.farm import render_progressive, warm_pool

#: (name, scene file, render overrides[, pass engine options]). The lecture's own algorithm, then
#: one change at a time from the default (sobol, cosine, throughput roulette, exact Fresnel, nee).
#: "adaptive" is the default with adaptive sampling (tracer.adaptive), what a time-limited job gets.
CONFIGS = [
    ("lecture (smallpaint_lecture.json)", "smallpaint_lecture.json", {}),
    ("default: sobol, cosine, nee", None, {}),
    ("adaptive: default + adaptive sampling", None, {}, {"adaptive": True}),
    ("sampler random", None, {"sampler": "random"}),
    ("sampler halton", None, {"sampler": "halton"}),
    ("sampler painterly (biased)", None, {"sampler": "painterly"}),
    ("uniform hemisphere", None, {"diffuse_sampling": "uniform"}),
    ("path (no NEE)", None, {"integrator": "path"}),
]


@dataclass
class Curve:
    name: str
    points: list = field(default_factory=list)  # (seconds, spp, true relmse, estimated relmse)

    @property
    def final(self):
        return self.points[-1]


def load_reference(path: str) -> np.ndarray:
    if path.endswith(".npy"):
        return np.load(path).astype(np.float64)
    return read_image(path)[..., :3].astype(np.float64)


def run(scene_path: str | None, reference: str, reference_variance: str | None, workers: int,
        seconds: float, tile_size: int, max_spp: int, configs=CONFIGS) -> list[Curve]:
    ref = load_reference(reference)
    ref_var = np.load(reference_variance) if reference_variance else None
    curves = []
    pool = LocalPool(workers)
    try:
        for name, scene_file, overrides, *options in configs:
            options = options[0] if options else {}
            data = load_scene(scene_file or scene_path).model_dump(mode="json")
            data["render"].update(overrides, width=ref.shape[1], height=ref.shape[0], spp=max_spp)
            folder = scene_file_path(scene_file or scene_path).resolve().parent
            scene = parse_scene(data, base_dir=folder)
            compiled = compile_scene(scene)
            warm_up(compiled)
            warm_pool(pool, compiled)
            independent = scene.render.independent_samples
            curve = Curve(name)
            # The film after each pass, measured once the render is over: measured at once, in
            # this process, the errors took 25 ms a pass at 256x256 from the cores the workers
            # render on, and the run's time counted them (a copy takes 2 ms; one per pass, at
            # most len(pass_schedule(max_spp)) of them).
            landed = []

            def on_pass(film, elapsed, landed=landed) -> bool:
                landed.append((elapsed, copy.deepcopy(film)))
                return elapsed >= seconds

            render_progressive(compiled, pool, tile_size, pass_schedule(max_spp), on_pass=on_pass,
                               independent_samples=independent, **options)
            for elapsed, film in landed:
                curve.points.append((elapsed, film.spp_done, relmse(film.image(), ref, ref_var),
                                     film.estimated_relmse(independent)))
            curves.append(curve)
            s, spp, err, est = curve.final
            print(f"{name:36s} {spp:6d} spp {s:7.2f} s  relMSE {err:.4g}  x s = {err * s:.4g}  "
                  f"estimate/true {est / err:.2f}", flush=True)
    finally:
        pool.shutdown()
    return curves


def table(curves: list[Curve], workers: int) -> str:
    lines = [f"Machine: {platform.machine()}, {os.cpu_count()} cores, {workers} workers. relMSE "
             "against the reference, less its own variance; lower relMSE x seconds is better.", "",
             "| configuration | spp | seconds | relMSE | relMSE x s | estimate / true |",
             "|---|---|---|---|---|---|"]
    for c in curves:
        s, spp, err, est = c.final
        lines.append(f"| {c.name} | {spp} | {s:.2f} | {err:.4g} | {err * s:.4g} | {est / err:.2f} |")
    return "\n".join(lines)


def write_outputs(curves: list[Curve], out_dir: str, workers: int) -> None:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "convergence.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["configuration", "seconds", "spp", "relmse", "estimated_relmse"])
        for c in curves:
            for p in c.points:
                w.writerow([c.name, *p])
    (out / "convergence.md").write_text(table(curves, workers) + "\n")
    try:
        import matplotlib
    except ImportError:  # the plot is optional: the table and the CSV hold every figure
        print(f"{out / 'convergence.png'}: not drawn (matplotlib is not installed: "
              "pip install 'paintfarm[bench]')", file=sys.stderr)
        return
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 5), dpi=110)
    for c in curves:
        pts = [p for p in c.points if p[2] > 0]
        ax.loglog([p[0] for p in pts], [p[2] for p in pts], marker="o", ms=3, label=c.name)
    ax.set_xlabel("wall time rendering (s)")
    ax.set_ylabel("relMSE vs reference")
    ax.set_title(f"Error against run time ({workers} workers, {platform.machine()})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "convergence.png")
