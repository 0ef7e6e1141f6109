"""Compile time and reference-count call sites of a scene's tile kernel, for one or more trees.

    python bench/kernel_refcounts.py TREE [TREE ...] [--scene smallpaint.json] [--repeat 1]

For each tree (a checkout of paintfarm; its tracer/ is imported), in turn: a fresh process on an
empty PAINTFARM_CACHE_DIR compiles the scene's kernel (tracer.tiles.warm_up), and prints the
seconds it took (wall and process CPU) and how many NRT_incref / NRT_decref calls the optimized
LLVM IR of render_tile_kernel contains (static call sites: a count of where Numba's reference
counting survived LLVM's pruning, not of how often it runs).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

CHILD = r"""
import json, re, sys, time
from tracer import compile_scene, load_scene, parse_scene, scene_path
from tracer.specialise import kernel_module
from tracer.tiles import warm_up
name = sys.argv[1]
scene = compile_scene(parse_scene(load_scene(name).model_dump(mode="json"),
                                  base_dir=scene_path(name).resolve().parent))
t0, c0 = time.perf_counter(), time.process_time()
warm_up(scene)
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
ir = "".join(kernel_module(scene.features).render_tile_kernel.inspect_llvm().values())
print(json.dumps({"compile_wall_s": wall, "compile_cpu_s": cpu,
                  "incref_sites": len(re.findall(r"call void @NRT_incref", ir)),
                  "decref_sites": len(re.findall(r"call void @NRT_decref", ir))}))
"""


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("trees", nargs="+")
    p.add_argument("--scene", default="smallpaint.json")
    p.add_argument("--repeat", type=int, default=1)
    args = p.parse_args()
    for _ in range(args.repeat):
        for tree in args.trees:
            with tempfile.TemporaryDirectory(prefix="paintfarm-cache-") as cache:
                env = dict(os.environ, PAINTFARM_CACHE_DIR=cache)
                out = subprocess.run([sys.executable, "-c", CHILD, args.scene], cwd=tree, env=env,
                                     capture_output=True, text=True, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            print(f"{tree}: compile {r['compile_wall_s']:.1f} s wall, {r['compile_cpu_s']:.1f} s CPU;"
                  f" NRT_incref sites {r['incref_sites']}, NRT_decref sites {r['decref_sites']}")


if __name__ == "__main__":
    main()
