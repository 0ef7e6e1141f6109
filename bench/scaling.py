#!/usr/bin/env python3
"""How per-ray cost grows with the scene: rays/s for meshes of 10 to 1M triangles and for 10k
spheres, BVH build time, bytes per triangle, peak memory, tile-task overhead, and where the BVH
starts to beat the linear loop.

  flock /tmp/paintfarm-bench.lock .venv/bin/python bench/scaling.py [--size 96] [--spp 8]

Each scene is generated into a temporary folder (the mesh as a binary PLY next to its scene
file) and rendered by `paintfarm bench --json` (2 local workers); peak memory is the largest
sum of resident memory over that command's process tree (bench process + workers), sampled
every 50 ms. --keep DIR keeps the generated scenes (for bench/vs_mitsuba_mesh.sh).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import trimesh

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tracer import compile_scene, load_scene  # noqa: E402
from tracer import constants as C  # noqa: E402
from tracer.bvh import build_bvh  # noqa: E402

#: (rows, columns) of quads of each mesh: 2 rows x columns triangles.
GRIDS = {10: (1, 5), 1_000: (20, 25), 100_000: (200, 250), 1_000_000: (500, 1000)}
WHITE = {"type": "diffuse", "albedo": 0.7}


def room(objects: list, size: int, spp: int, name: str) -> dict:
    """A closed box of planes lit by one sphere, the camera inside looking at the centre."""
    walls = [{"type": "plane", "point": p, "normal": n, "material": WHITE} for p, n in [
        ([0, -1, 0], [0, 1, 0]), ([0, 1, 0], [0, -1, 0]), ([0, 0, -1], [0, 0, 1]),
        ([0, 0, 3.6], [0, 0, -1]), ([-1, 0, 0], [1, 0, 0]), ([1, 0, 0], [-1, 0, 0])]]
    lamp = {"type": "sphere", "center": [0, 0.8, 0.4], "radius": 0.12,
            "material": {"type": "diffuse", "albedo": 0, "emission": 40}}
    return {"name": name, "camera": {"position": [0, 0, 3.4], "look_at": [0, -0.2, 0], "fov": 40},
            "objects": walls + [lamp] + objects,
            "render": {"width": size, "height": size, "spp": spp, "sampler": "random"}}


def wavy_grid(rows: int, cols: int) -> trimesh.Trimesh:
    """rows x cols quads over [-0.9, 0.9]^2 (x, z), a wavy height field around y = -0.4."""
    x, z = np.meshgrid(np.linspace(-0.9, 0.9, cols + 1), np.linspace(-0.9, 0.9, rows + 1))
    y = -0.4 + 0.15 * np.sin(5 * x) * np.cos(5 * z)
    v = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    idx = np.arange(v.shape[0]).reshape(rows + 1, cols + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, d, c], -1).reshape(-1, 3), np.stack([a, c, b], -1).reshape(-1, 3)])
    return trimesh.Trimesh(v, faces, process=False)


#: The OBJ model: an icosphere subdivided 6 times (20 * 4^6 triangles), its surface bumped.
BLOB_SUBDIVISIONS = 6
BLOB_TRIANGLES = 20 * 4 ** BLOB_SUBDIVISIONS


def blob() -> trimesh.Trimesh:
    """A closed, bumpy ball of BLOB_TRIANGLES triangles on the room's floor: a watertight model
    with curvature everywhere, unlike the height-field grids."""
    m = trimesh.creation.icosphere(subdivisions=BLOB_SUBDIVISIONS)
    v = m.vertices
    bump = 1.0 + 0.08 * np.sin(7 * v[:, 0]) * np.sin(9 * v[:, 1]) * np.sin(8 * v[:, 2])
    v = v * (0.45 * bump)[:, None] + np.array([0.0, -0.5, 0.3])
    return trimesh.Trimesh(v, m.faces, process=False)


def random_spheres(n: int, seed: int = 1) -> list:
    rng = np.random.default_rng(seed)
    c = rng.uniform([-0.9, -0.9, -0.9], [0.9, 0.4, 1.5], (n, 3))
    r = rng.uniform(0.01, 0.03, n)
    return [{"type": "sphere", "center": ci.tolist(), "radius": float(ri), "material": WHITE}
            for ci, ri in zip(c, r)]


def peak_tree_rss(proc: subprocess.Popen, stop: threading.Event, out: list) -> None:
    peak = 0
    root = psutil.Process(proc.pid)
    while not stop.is_set():
        try:
            total = root.memory_info().rss + sum(ch.memory_info().rss for ch in root.children(recursive=True))
            peak = max(peak, total)
        except psutil.Error:
            pass
        time.sleep(0.05)
    out.append(peak)


def bench(scene_file: Path, workers: int) -> dict:
    cmd = [sys.executable, "-m", "service.cli", "bench", str(scene_file), "--json", "--workers", str(workers)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stop, peak = threading.Event(), []
    sampler = threading.Thread(target=peak_tree_rss, args=(proc, stop, peak))
    sampler.start()
    out, err = proc.communicate()
    stop.set()
    sampler.join()
    if proc.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{err}")
    result = json.loads(out.strip().splitlines()[-1])
    result["peak_rss_mb"] = round(peak[0] / 2**20)
    return result


def task_overhead(scene, repeats: int = 10) -> tuple[float, float]:
    """Seconds per 1-pixel, 1-sample tile task, the scene sent with every task vs once."""
    from workers import LocalPool, TileTask
    from tracer import Rect
    out = []
    for ship_once in (False, True):
        pool = LocalPool(1, ship_scenes_once=ship_once)
        try:
            pool.submit(TileTask(scene, Rect(0, 0, 1, 1), 0, 1)).result()  # kernel load
            t0 = time.perf_counter()
            for i in range(repeats):
                pool.submit(TileTask(scene, Rect(0, 0, 1, 1), 0, 1)).result()
            out.append((time.perf_counter() - t0) / repeats)
        finally:
            pool.shutdown()
    return out[0], out[1]


def crossover(size: int, spp: int) -> list[tuple[int, float, float]]:
    """Rays/s of the lecture's room plus n small spheres, linear loop vs BVH, in this process."""
    from tests.helpers import render
    from tracer import parse_scene
    from tracer.scene import Sphere
    rows = []
    base = load_scene().model_dump(mode="json")
    rng = np.random.default_rng(2)
    default = C.BVH_MIN_OBJECTS
    for n in (0, 12, 28, 60, 124, 252):
        d = json.loads(json.dumps(base))
        c = rng.uniform([-2.5, -2.3, -5.3], [2.5, 2.5, -2.0], (n, 3))
        d["objects"] += [{"type": "sphere", "center": ci.tolist(), "radius": float(rng.uniform(0.05, 0.15)),
                          "material": WHITE} for ci in c]
        d["render"].update(width=size, height=size, spp=spp, sampler="random")
        sc = parse_scene(d)
        speeds = []
        for threshold in (10**9, 1):
            C.BVH_MIN_OBJECTS = threshold
            render(sc, spp=1)  # compile / load the kernel
            best = 0.0
            for _ in range(3):
                t0 = time.perf_counter()
                film = render(sc)
                best = max(best, film.rays / (time.perf_counter() - t0))
            speeds.append(best)
        C.BVH_MIN_OBJECTS = default
        rows.append((sum(isinstance(o, Sphere) for o in sc.objects), speeds[0], speeds[1]))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", type=Path, help="write the generated scenes here and keep them")
    ap.add_argument("--skip-crossover", action="store_true")
    ap.add_argument("--crossover-only", action="store_true")
    ap.add_argument("--generate-only", action="store_true", help="write the scenes to --keep, stop")
    args = ap.parse_args()
    if args.crossover_only:
        return print_crossover()
    folder = args.keep or Path(tempfile.mkdtemp(prefix="paintfarm-scaling-"))
    folder.mkdir(parents=True, exist_ok=True)
    print(f"scenes in {folder}; {args.size}x{args.size}, {args.spp} spp, {args.workers} workers")
    rows = []
    for n, (r, c) in GRIDS.items():
        wavy_grid(r, c).export(folder / f"grid_{n}.ply")
        scene = room([{"type": "mesh", "file": f"grid_{n}.ply", "material": WHITE}], args.size,
                     args.spp, f"grid_{n}")
        (folder / f"grid_{n}.json").write_text(json.dumps(scene))
        rows.append((f"{n} triangles", folder / f"grid_{n}.json", n))
    blob().export(folder / "blob.obj")  # an OBJ model, as students bring them
    scene = room([{"type": "mesh", "file": "blob.obj", "material": WHITE}], args.size, args.spp,
                 "blob_obj")
    (folder / "blob_obj.json").write_text(json.dumps(scene))
    rows.append((f"{BLOB_TRIANGLES} triangles, OBJ", folder / "blob_obj.json", BLOB_TRIANGLES))
    spheres = room(random_spheres(10_000), args.size, args.spp, "spheres_10k")
    (folder / "spheres_10k.json").write_text(json.dumps(spheres))
    rows.append(("10k spheres", folder / "spheres_10k.json", 0))
    if args.generate_only:
        return

    print(f"\n{'scene':>18} {'rays/s':>12} {'rays/sample':>11} {'compile_s':>9} {'bvh_build_s':>11} "
          f"{'bytes/tri':>9} {'scene_MB':>8} {'peak_RSS_MB':>11}")
    results = {}
    for label, path, n in rows:
        sc = load_scene(path)
        t0 = time.perf_counter()
        compiled = compile_scene(sc)
        compile_s = time.perf_counter() - t0
        g = compiled.geometry
        lo = np.concatenate([g[0][:, :3] - g[0][:, 3:], g[6].reshape(-1, 3, 3).min(axis=1)])
        hi = np.concatenate([g[0][:, :3] + g[0][:, 3:], g[6].reshape(-1, 3, 3).max(axis=1)])
        t0 = time.perf_counter()
        build_bvh(lo, hi)
        build_s = time.perf_counter() - t0
        per_tri = compiled.nbytes() / n if n else float("nan")
        r = bench(path, args.workers)
        results[label] = (r, compiled)
        print(f"{label:>18} {r['rays_per_s']:>12,} {r['rays_per_sample']:>11} {compile_s:>9.2f} "
              f"{build_s:>11.3f} {per_tri:>9.0f} {compiled.nbytes() / 1e6:>8.1f} {r['peak_rss_mb']:>11}")
    big = results["1000000 triangles"][1]
    small = results["1000 triangles"][0]["rays_per_s"]
    print(f"\n1M triangles at {results['1000000 triangles'][0]['rays_per_s'] / small:.2f}x the rays/s "
          f"of 1k triangles")
    every, once = task_overhead(big)
    print(f"tile-task overhead, 1M-triangle scene ({big.nbytes() / 1e6:.0f} MB): {every * 1e3:.1f} ms "
          f"with the scene in every task, {once * 1e3:.1f} ms sent once per worker ({every / once:.0f}x)")
    if not args.skip_crossover:
        print_crossover()


def print_crossover() -> None:
    print("\nlinear loop vs BVH, the lecture's room plus n spheres (in-process, 1 core, best of 3):")
    print(f"{'bounded objects':>16} {'linear rays/s':>14} {'bvh rays/s':>12} {'bvh/linear':>10}")
    for count, lin, bvh in crossover(48, 16):
        print(f"{count:>16} {lin:>14,.0f} {bvh:>12,.0f} {bvh / lin:>10.2f}")


if __name__ == "__main__":
    main()
