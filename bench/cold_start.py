"""Cold start: how long a fresh machine (an empty kernel cache) takes to its first images.

  flock /tmp/paintfarm-bench.lock .venv/bin/python bench/cold_start.py [--tree PATH] [--only a,b,c]

Every measurement gets a fresh PAINTFARM_CACHE_DIR (nothing compiled) and runs the code of the
checkout at --tree (default: this one; give an older checkout to compare):
  (a) `paintfarm render` of the room, 1 spp: the command's wall time, start to image written;
  (b) a fresh `paintfarm serve` (prewarm on, as shipped), a scene POSTed as soon as /health
      answers: seconds to its first PNG, for the room (a built-in scene the prewarm compiles
      first) and for a scene of features no built-in scene has (spheres of glass);
  (c) the same fresh service, six jobs of six distinct feature sets POSTed at once
      (tests/data/feature_scenes.json): seconds from the POST to each one's first PNG.
After the install step (`paintfarm warm --universal-only`, timed once, into a fresh cache that
every measurement below shares; no scene's own kernel is in it):
  (d) `paintfarm render`, 1 spp, of every built-in scene and of the example course's conductors
      and textures: each command's wall time, start to image written (their own kernels compile
      in the background and are abandoned when the command ends);
  (e) a fresh `paintfarm serve` on that cache, the six feature sets and the course's conductors
      POSTed at once: seconds to each one's first PNG.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.service.conftest import Server  # noqa: E402

SCENES = json.loads((ROOT / "tests" / "data" / "feature_scenes.json").read_text())


#: Scenes of (d) and (e) beyond the built-in ones: the course's conductors and rough glass, and
#: its textured mesh.
COURSE_SCENES = {"oscar": ROOT / "examples" / "course" / "oscar.json",
                 "lena": ROOT / "examples" / "course" / "lena" / "scene.json"}


def fresh_env(tmp: Path) -> dict:
    cache = Path(tempfile.mkdtemp(dir=tmp, prefix="cache-"))
    return {**os.environ, "PAINTFARM_CACHE_DIR": str(cache)}


def cli_render(tree: Path, tmp: Path, scene: str = "smallpaint.json", env: dict | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "service.cli", "render", str(scene), "--spp", "1",
                    "--workers", "2", "--quiet", "-o", str(tmp / "a.png")], cwd=tree,
                   env=env or fresh_env(tmp), check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def warmed_env(tree: Path, tmp: Path) -> tuple[dict, float]:
    """A fresh cache after the install step (`paintfarm warm --universal-only`); its seconds."""
    env = fresh_env(tmp)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "service.cli", "warm", "--universal-only"], cwd=tree,
                   env=env, check=True, stdout=subprocess.DEVNULL)
    return env, time.perf_counter() - t0


def first_images(client: httpx.Client, scenes: dict[str, dict], timeout: float = 600) -> dict:
    """POST every scene at once; name -> seconds from its POST to its first PNG, and "post_s"
    -> the slowest POST's answer time (a service compiling in its own process answers late)."""
    posted, slowest = {}, 0.0
    for name, scene in scenes.items():
        t0 = time.perf_counter()
        r = client.post("/jobs", json={"scene": scene, "name": name})
        r.raise_for_status()
        posted[name] = (r.json()["id"], t0)
        slowest = max(slowest, time.perf_counter() - t0)
    out: dict[str, float] = {}
    deadline = time.perf_counter() + timeout
    while len(out) < len(posted) and time.perf_counter() < deadline:
        for name, (job_id, t0) in posted.items():
            if name not in out and client.get(f"/jobs/{job_id}/image.png").status_code == 200:
                out[name] = round(time.perf_counter() - t0, 1)
        time.sleep(0.1)
    out["post_s"] = round(slowest, 2)
    return out


def service(tree: Path, tmp: Path, scenes: dict[str, dict], env: dict | None = None) -> dict:
    data = Path(tempfile.mkdtemp(dir=tmp, prefix="data-"))
    server = Server(data, workers=2, env=env or fresh_env(tmp), root=tree).start()
    try:
        with httpx.Client(base_url=server.url, timeout=300) as client:
            return first_images(client, scenes)
    finally:
        server.stop()


def room() -> dict:
    d = json.loads((ROOT / "tracer" / "scenes" / "smallpaint.json").read_text())
    d["render"].update(width=64, height=64, spp=4)
    return d


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", type=Path, default=ROOT, help="checkout whose code runs")
    ap.add_argument("--only", default="a,b,c,d,e", help="which measurements (a, b, c, d, e)")
    args = ap.parse_args()
    only = set(args.only.split(","))
    print(f"tree {args.tree}  machine {platform.machine()} {os.cpu_count()} cores  "
          f"load {os.getloadavg()[0]:.2f}", flush=True)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        if "a" in only:
            print(f"(a) paintfarm render, room, 1 spp, fresh: {cli_render(args.tree, tmp):.1f} s", flush=True)
        if "b" in only:
            for name, scene in [("room", room()), ("spheres_glass", SCENES["spheres_glass"])]:
                t = service(args.tree, tmp, {name: scene})
                print(f"(b) fresh service, POST {name} -> first PNG: {t.get(name, 'timeout')} s "
                      f"(POST answered in {t['post_s']} s)", flush=True)
        if "c" in only:
            t = service(args.tree, tmp, SCENES)
            print("(c) fresh service, 6 feature sets POSTed at once -> first PNG each (s): "
                  + ", ".join(f"{n} {t.get(n, 'timeout')}" for n in SCENES)
                  + f"; slowest POST answered in {t.pop('post_s')} s; last first PNG "
                  f"{max(t.values(), default=float('nan'))} s", flush=True)
        if only & {"d", "e"}:
            env, seconds = warmed_env(args.tree, tmp)
            print(f"install step: paintfarm warm --universal-only {seconds:.1f} s", flush=True)
            if "d" in only:
                from tracer import builtin_scenes
                for name in [*sorted(builtin_scenes()), *COURSE_SCENES]:
                    scene = COURSE_SCENES.get(name, name)
                    print(f"(d) paintfarm render {name}, 1 spp, after the install step: "
                          f"{cli_render(args.tree, tmp, scene, env):.1f} s", flush=True)
            if "e" in only:
                scenes = dict(SCENES)
                for name, path in [("oscar", COURSE_SCENES["oscar"])]:  # lena's files need an upload
                    d = json.loads(path.read_text())
                    d["render"].update(width=64, height=64, spp=4)
                    scenes[name] = d
                t = service(args.tree, tmp, scenes, env)
                print("(e) fresh service after the install step, 7 scenes POSTed at once -> first "
                      "PNG each (s): " + ", ".join(f"{n} {t.get(n, 'timeout')}" for n in scenes)
                      + f"; slowest POST answered in {t.pop('post_s')} s; last first PNG "
                      f"{max(t.values(), default=float('nan'))} s", flush=True)


if __name__ == "__main__":
    main()
