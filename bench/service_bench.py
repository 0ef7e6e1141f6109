"""Service speed: a job through the HTTP service, watched by a viewer, against `paintfarm bench`
on the same pool size; and the time from POST to the first preview image (warm, cold caches).

    flock /tmp/paintfarm-bench.lock .venv/bin/python bench/service_bench.py \
        [--size 256] [--spp 64] [--workers 2] [--repeats 5] [--no-cold] [--nice-compare] \
        [--compare-root OTHER_CHECKOUT]

One warm server; then --repeats rounds of `paintfarm bench`, the same bench at the service's
worker niceness (PAINTFARM_WORKER_NICE, 10: on a shared host nice-10 workers yield to other
work that nice-0 bench workers take from, so this is the like-for-like figure), and the same
scene and spp as a service job whose PNG a viewer fetches every --poll seconds; with
--compare-root, also the job on a server running that checkout's code (before/after side by
side). The order rotates round by round so a drift in the machine's load falls on all alike.
Prints every round and the medians, the service process's CPU seconds per job (what the
service spends beside the workers: a figure the machine's load barely moves) and the viewer's
own (this process's) CPU seconds per job, which it takes from the same cores.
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


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench_sps(size: int, spp: int, workers: int, nice: int = 0) -> float:
    cmd = [sys.executable, "-m", "service.cli", "bench", "--size", f"{size}x{size}", "--spp",
           str(spp), "--workers", str(workers), "--json"]
    out = subprocess.run((["nice", "-n", str(nice)] if nice else []) + cmd, cwd=ROOT, check=True,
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
    ap.add_argument("--worker-nice", type=int, default=10,
                    help="PAINTFARM_WORKER_NICE of the servers, and the niced bench's nice")
    ap.add_argument("--compare-root", type=Path,
                    help="another checkout (e.g. a git worktree of main): its server's job too")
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
        env = {"PAINTFARM_WORKER_NICE": str(args.worker_nice)}
        servers = {"service": Server(Path(tmp) / "warm", workers=args.workers,
                                     env={**env, "PYTHONPATH": str(ROOT)})}
        if args.compare_root:
            root = args.compare_root.resolve()  # its code, not this checkout's on PYTHONPATH
            servers["compare"] = Server(Path(tmp) / "compare", workers=args.workers,
                                        env={**env, "PYTHONPATH": str(root)}, root=root)
        kinds = ["bench", f"bench nice {args.worker_nice}", *servers]
        rounds, lat, cpu, record = [], [], {k: [] for k in servers}, None
        viewer_cpu = {k: [] for k in servers}  # the polling client's own CPU, on the same cores
        try:
            for server in servers.values():
                server.start()
                first_preview(server, 64)  # load the kernel into every worker
            warm_s = min(first_preview(servers["service"], 512) for _ in range(3))
            for k in range(args.repeats):
                order = kinds[k % len(kinds):] + kinds[:k % len(kinds)]
                got = {}
                for what in order:
                    if what == "bench":
                        got[what] = bench_sps(args.size, args.spp, args.workers)
                    elif what.startswith("bench nice"):
                        got[what] = bench_sps(args.size, args.spp, args.workers, args.worker_nice)
                    else:
                        pid = servers[what].proc.pid
                        c0, v0 = cpu_seconds(pid), time.process_time()
                        wall, lat_k, rec = viewed_job(servers[what], args.size, args.spp, args.poll)
                        cpu[what].append(cpu_seconds(pid) - c0)
                        viewer_cpu[what].append(time.process_time() - v0)
                        got[what] = samples / wall
                        # The record's own span: the same job less the viewer's poll interval.
                        got[f"{what} record"] = samples / (rec["finished_at"] - rec["created_at"])
                        if what == "service":
                            lat += lat_k
                            record = rec
                rounds.append(got)
                print(f"round {k + 1} ({order[0]} first): " + ", ".join(
                    f"{w} {got[w]:,.0f}" for w in kinds) + " samples/s; service / bench "
                    f"{got['service'] / got['bench']:.3f}", flush=True)
        finally:
            for server in servers.values():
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
    med = {w: statistics.median(r[w] for r in rounds) for w in kinds}
    print("| measure | value |\n|---|---|")
    for w in kinds:
        name = {"bench": "`paintfarm bench` samples/s",
                "service": "service job samples/s (POST to done, wall)",
                "compare": f"the same job on {args.compare_root} samples/s"}.get(
                    w, f"`paintfarm bench` at nice {args.worker_nice} samples/s")
        print(f"| {name}, median of {len(rounds)} | {med[w]:,.0f} |")
    for w in servers:
        for base in kinds[:2]:
            for span in ("", " record"):
                ratios = [r[w + span] / r[base] for r in rounds]
                what = ("POST to done seen by the viewer" if not span else
                        "created to finished in the job record")
                print(f"| {w} / {base}, {what}, median of the rounds (min - max) | "
                      f"**{statistics.median(ratios):.3f}** ({min(ratios):.3f} - "
                      f"{max(ratios):.3f}) |")
        print(f"| {w} process CPU per job, median | {statistics.median(cpu[w]):.2f} s |")
        print(f"| the viewer's own CPU per {w} job (this process: HTTP client), median | "
              f"{statistics.median(viewer_cpu[w]):.2f} s |")
    print(f"| service job samples/s (render time in the job record), last | "
          f"{record['samples_per_s']:,.0f} |")
    for nice, values in ((args.worker_nice, lat), (0, sorted(lat0))):
        if values:
            print(f"| viewer's PNG + record poll during the job, workers nice {nice}, median / p95 / "
                  f"max | {pct(values, 0.5):.1f} / {pct(values, 0.95):.1f} / {pct(values, 1):.1f} ms |")
    print(f"| first 512x512 preview after POST, warm kernel cache | {warm_s:.2f} s |")
    print(f"| first 512x512 preview after POST, cold cache (compiles) | {cold_s:.2f} s |")
    print(f"load average at the end: {'/'.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
