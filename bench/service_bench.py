"""Service speed: a job through the HTTP service, watched by a viewer, against `paintfarm bench`
on the same pool size; and the time from POST to the first preview image (warm, cold caches).

    flock /tmp/paintfarm-bench.lock .venv/bin/python bench/service_bench.py \
        [--size 256] [--spp 64] [--workers 2] [--repeats 5] [--no-cold] [--nice-compare]

One warm server; then --repeats pairs of (`paintfarm bench`, the same scene and spp as a service
job whose PNG a viewer fetches every --poll seconds), the order alternating pair by pair so a
drift in the machine's load falls on both sides alike. Prints every pair and the medians.
"""
import argparse
import json
import os
import platform
import statistics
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


def viewed_job(server: Server, size: int, spp: int, poll: float):
    """(wall seconds POST to done, sorted latencies of the viewer's requests, final record) of
    one job whose viewer fetches its whole PNG (no ETag: the worst case) and its record every
    poll seconds."""
    with server.client() as c:
        t0 = time.perf_counter()
        job = c.post("/jobs", json={"scene": room(size, size, spp=spp)}).json()
        latencies = []
        while True:
            t1 = time.perf_counter()
            c.get(f"/jobs/{job['id']}/image.png")
            status = c.get(f"/jobs/{job['id']}").json()["status"]
            latencies.append(time.perf_counter() - t1)
            if status in ("done", "failed", "canceled"):
                break
            time.sleep(max(0.0, poll - (time.perf_counter() - t1)))
        wall = time.perf_counter() - t0
        return wall, sorted(latencies), wait_job(c, job["id"])


def bench_sps(size: int, spp: int, workers: int) -> float:
    out = subprocess.run(
        [sys.executable, "-m", "service.cli", "bench", "--size", f"{size}x{size}", "--spp",
         str(spp), "--workers", str(workers), "--json"], cwd=ROOT, check=True,
        capture_output=True, text=True).stdout
    return json.loads(out)["samples_per_s"]


def pct(values, q: float) -> float:
    return 1000 * values[int(q * (len(values) - 1))]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--poll", type=float, default=0.1, help="the viewer's poll interval, s")
    ap.add_argument("--no-cold", action="store_true", help="skip the cold-cache first preview")
    ap.add_argument("--nice-compare", action="store_true",
                    help="also one job with workers at nice 0, for the viewer's latency")
    args = ap.parse_args()
    samples = args.size * args.size * args.spp
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load average "
          f"{'/'.join(f'{v:.2f}' for v in os.getloadavg())}; {args.workers} workers; smallpaint "
          f"room {args.size}x{args.size}, {args.spp} spp; viewer polls every {args.poll} s")
    cold_s = float("nan")
    with tempfile.TemporaryDirectory() as tmp:
        if not args.no_cold:
            env = {"PAINTFARM_CACHE_DIR": str(Path(tmp) / "cold-cache")}
            cold = Server(Path(tmp) / "cold", workers=args.workers, env=env).start()
            try:
                cold_s = first_preview(cold, 512)
            finally:
                cold.stop()
        server = Server(Path(tmp) / "warm", workers=args.workers).start()
        try:
            first_preview(server, 64)  # load the kernel into every worker
            warm_s = min(first_preview(server, 512) for _ in range(3))
            pairs, lat, record = [], [], None
            for k in range(args.repeats):
                order = ("bench", "service") if k % 2 == 0 else ("service", "bench")
                got = {}
                for what in order:
                    if what == "bench":
                        got[what] = bench_sps(args.size, args.spp, args.workers)
                    else:
                        wall, lat_k, record = viewed_job(server, args.size, args.spp, args.poll)
                        got[what] = samples / wall
                        lat += lat_k
                pairs.append((got["bench"], got["service"]))
                print(f"pair {k + 1} ({order[0]} first): bench {got['bench']:,.0f} samples/s, "
                      f"service {got['service']:,.0f}, service / bench "
                      f"{got['service'] / got['bench']:.3f}", flush=True)
        finally:
            server.stop()
        lat0 = []
        if args.nice_compare:
            s0 = Server(Path(tmp) / "nice0", workers=args.workers,
                        env={"PAINTFARM_WORKER_NICE": "0"}).start()
            try:
                first_preview(s0, 64)
                lat0 = viewed_job(s0, args.size, args.spp, args.poll)[1]
            finally:
                s0.stop()
    lat.sort()
    ratios = [s / b for b, s in pairs]
    print("| measure | value |\n|---|---|")
    print(f"| paintfarm bench samples/s, median of {len(pairs)} | "
          f"{statistics.median(b for b, _ in pairs):,.0f} |")
    print(f"| service job samples/s (POST to done, wall), median | "
          f"{statistics.median(s for _, s in pairs):,.0f} |")
    print(f"| service job samples/s (render time in the job record), last | "
          f"{record['samples_per_s']:,.0f} |")
    print(f"| service / bench, median of the pairs (min - max) | **{statistics.median(ratios):.3f}** "
          f"({min(ratios):.3f} - {max(ratios):.3f}) |")
    for nice, values in ((10, lat), (0, sorted(lat0))):
        if values:
            print(f"| viewer's PNG + record poll during the job, workers nice {nice}, median / p95 / "
                  f"max | {pct(values, 0.5):.1f} / {pct(values, 0.95):.1f} / {pct(values, 1):.1f} ms |")
    print(f"| first 512x512 preview after POST, warm kernel cache | {warm_s:.2f} s |")
    print(f"| first 512x512 preview after POST, cold cache (compiles) | {cold_s:.2f} s |")
    print(f"load average at the end: {'/'.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
