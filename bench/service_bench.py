"""Service speed: a job through the HTTP service against `paintfarm bench` on the same pool size,
and the time from POST to the first preview image (warm and cold kernel caches).

    .venv/bin/python bench/service_bench.py [--spp 256] [--workers 2]
"""
import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.service.conftest import Server, room, wait_job  # noqa: E402


def first_preview(server: Server, size: int) -> float:
    with server.client() as c:
        t0 = time.perf_counter()
        job = c.post("/jobs", json={"scene": room(size, size, spp=256)}).json()
        while c.get(f"/jobs/{job['id']}/image.png").status_code != 200:
            time.sleep(0.005)
        dt = time.perf_counter() - t0
        c.post(f"/jobs/{job['id']}/cancel")
        wait_job(c, job["id"])
        return dt


def timed_job(server: Server, size: int, spp: int):
    """(wall seconds, GET /jobs/{id} latencies polled every 50 ms, final record) of one job."""
    with server.client() as c:
        t0 = time.perf_counter()
        job = c.post("/jobs", json={"scene": room(size, size, spp=spp)}).json()
        latencies = []
        while True:
            t1 = time.perf_counter()
            status = c.get(f"/jobs/{job['id']}").json()["status"]
            latencies.append(time.perf_counter() - t1)
            if status in ("done", "failed", "canceled"):
                break
            time.sleep(0.05)
        done = wait_job(c, job["id"], timeout=3600)
        return time.perf_counter() - t0, sorted(latencies), done


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-cold", action="store_true", help="skip the cold-cache first preview")
    args = ap.parse_args()
    cold_s = float("nan")
    with tempfile.TemporaryDirectory() as tmp:
        env = {"PAINTFARM_CACHE_DIR": str(Path(tmp) / "cold-cache")}
        if not args.no_cold:
            cold = Server(Path(tmp) / "cold", workers=args.workers, env=env).start()
            try:
                cold_s = first_preview(cold, 512)
            finally:
                cold.stop()

        runs = {}
        # Workers at the default lower priority (PAINTFARM_WORKER_NICE=10), then at the
        # service's own priority, for the API latency with and without.
        for nice in (10, 0):
            server = Server(Path(tmp) / f"warm-{nice}", workers=args.workers,
                            env={"PAINTFARM_WORKER_NICE": str(nice)}).start()
            try:
                first_preview(server, 64)  # load the kernel into every worker
                warm = min(first_preview(server, 512) for _ in range(3))
                runs[nice] = (warm, *timed_job(server, args.size, args.spp))
            finally:
                server.stop()
        warm_s, wall, latencies, done = runs[10]
    bench = json.loads(subprocess.run(
        [sys.executable, "-m", "service.cli", "bench", "--size", f"{args.size}x{args.size}", "--spp",
         str(args.spp), "--workers", str(args.workers), "--json"], cwd=ROOT, check=True,
        capture_output=True, text=True).stdout)
    samples = args.size * args.size * args.spp
    service_sps = samples / wall
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; {args.workers} workers; "
          f"smallpaint room {args.size}x{args.size}, {args.spp} spp")
    print("| measure | value |\n|---|---|")
    print(f"| paintfarm bench samples/s | {bench['samples_per_s']:,.0f} |")
    print(f"| service job samples/s (POST to done, wall) | {service_sps:,.0f} |")
    print(f"| service job samples/s (render time in job record) | {done['samples_per_s']:,.0f} |")
    print(f"| service / bench | {service_sps / bench['samples_per_s']:.2f} |")
    for nice, (_, wall_n, lat, _) in runs.items():
        print(f"| GET /jobs/{{id}} latency during the job, workers nice {nice}, median / p95 / max | "
              f"{1000 * lat[len(lat) // 2]:.1f} / {1000 * lat[int(0.95 * (len(lat) - 1))]:.1f} / "
              f"{1000 * lat[-1]:.1f} ms (service / bench {samples / wall_n / bench['samples_per_s']:.2f}) |")
    print(f"| first 512x512 preview after POST, warm kernel cache | {warm_s:.2f} s |")
    print(f"| first 512x512 preview after POST, cold cache (compiles) | {cold_s:.2f} s |")


if __name__ == "__main__":
    main()
