"""Compile cost per kernel variant: CPU seconds to compile each scene's tile kernel from an empty
kernel cache, for one or more checkouts side by side.

    python bench/compile_time.py [--trees A,B] [SCENE ...]   # SCENE may be `universal`

Every (tree, scene) runs in a fresh process with a fresh PAINTFARM_CACHE_DIR and renders one
2x2 tile at 1 spp; what is printed is that process's CPU seconds (user + system) for the first
render_tile, the compile, which on a shared machine is steadier than its wall time. Trees
alternate per scene. The default scenes are one per large feature set: the room, a textured
OBJ (Embree, image textures, checkerboard), metals and rough glass with a sky, the thin lens
under a sky map. `universal` compiles the universal kernel (every feature: what `paintfarm warm`
and the test session compile first) by rendering the room on it.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
DEFAULT_SCENES = ["tracer/scenes/smallpaint.json", "examples/course/nora/scene.json",
                  str(SHARED / "scenes" / "materials.json"), "tracer/scenes/sky_dof.json"]

CHILD = r"""
import json, resource, sys, time
from tracer import compile_scene, load_scene
from tracer.specialise import UNIVERSAL
from tracer.tiles import render_tile
scene = compile_scene(load_scene(sys.argv[1]))
variant = UNIVERSAL if sys.argv[2] == "universal" else None
def cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime
c0, t0 = cpu(), time.perf_counter()
render_tile(scene, 0, 0, 2, 2, 0, 1, variant=variant)
print(json.dumps({"tag": variant or scene.features.tag(), "cpu_s": cpu() - c0, "wall_s": time.perf_counter() - t0}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", default=DEFAULT_SCENES)
    ap.add_argument("--trees", default=str(ROOT), help="checkouts to compare, comma-separated")
    args = ap.parse_args()
    trees = [Path(t).resolve() for t in args.trees.split(",")]
    print(f"{os.uname().machine}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    for scene in args.scenes:
        variant = "universal" if scene == "universal" else "own"
        if scene == "universal":
            scene = "tracer/scenes/smallpaint.json"
        path = Path(scene) if Path(scene).is_absolute() else ROOT / scene
        for tree in trees:
            with tempfile.TemporaryDirectory() as cache:
                env = {**os.environ, "PYTHONPATH": str(tree), "PAINTFARM_CACHE_DIR": cache}
                out = subprocess.run([sys.executable, "-c", CHILD, str(path), variant], env=env, cwd=tree,
                                     capture_output=True, text=True, check=True).stdout
            r = json.loads(out.splitlines()[-1])
            print(f"{path.name:<22} {r['tag']:<18} {tree.name:<10} compile {r['cpu_s']:6.1f} s CPU "
                  f"({r['wall_s']:.1f} s wall)", flush=True)
    print(f"load after {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
