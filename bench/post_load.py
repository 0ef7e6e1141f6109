"""POST /jobs under load, measured by vegeta (an independent load generator) and by
bench/load.py's own open-loop client, while 8 room jobs saturate the workers.

    flock /tmp/paintfarm-bench.lock .venv/bin/python bench/post_load.py [--rate 200]
        [--seconds 10] [--workers 2] [--vegeta ~/go/bin/vegeta] [--root DIR ...]

Each --root (default: this checkout) gets a fresh server of its own in turn: the kernel is
warmed, 8 jobs of the 256x256 room start and render past their first short passes, then
vegeta POSTs a tiny 8x8 scene at --rate for --seconds (`vegeta attack | vegeta report`), and
then the open-loop client of bench/load.py does the same. Between the two, and at the end, the
jobs the POSTs queued are canceled. Several roots (e.g. /work/main and this checkout) measure
before and after side by side, on the same machine within minutes.
vegeta: `go install github.com/tsenart/vegeta/v12@v12.13.0` (it lands in ~/go/bin).
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.load import SATURATING_JOBS, STEADY_PASSES, Pool, fmt_ms, note, open_loop, row  # noqa: E402
from tests.service.conftest import Server, room, wait_job  # noqa: E402

#: The posted scene: tiny, so that what is measured is the request path, not the scene's size.
POST_SIZE = 8


def vegeta_attack(vegeta: str, url: str, body: Path, rate: int, seconds: float,
                  timeout: float, headers: dict) -> dict:
    """`vegeta attack` at rate for seconds; its JSON report (latencies in ns)."""
    targets = body.with_suffix(".targets")
    lines = [f"POST {url}/jobs", "Content-Type: application/json",
             *[f"{k}: {v}" for k, v in headers.items()], f"@{body}", ""]
    targets.write_text("\n".join(lines))
    attack = subprocess.Popen([vegeta, "attack", f"-targets={targets}", f"-rate={rate}/1s",
                               f"-duration={seconds}s", f"-timeout={timeout}s"],
                              stdout=subprocess.PIPE)
    report = subprocess.run([vegeta, "report", "-type=json"], stdin=attack.stdout,
                            capture_output=True, check=True, text=True).stdout
    attack.wait()
    return json.loads(report)


def vegeta_row(r: dict, rate: int) -> str:
    lat = r["latencies"]
    errors = r["requests"] - r["status_codes"].get("202", 0)
    codes = ", ".join(f"{k}: {v}" for k, v in r["status_codes"].items() if k != "202")
    return (f"| POST /jobs (vegeta) | {rate} | {r['requests']} sent, {r['throughput']:.0f}/s "
            f"answered | {lat['50th'] / 1e6:.1f} | {lat['99th'] / 1e6:.1f} | "
            f"{lat['max'] / 1e6:.1f} | {errors}{f' ({codes})' if codes else ''} |")


async def post_open_loop(port: int, args, body: bytes) -> dict:
    pool = Pool(port, {})
    try:
        return await open_loop(pool, "POST", "/jobs", args.rate, args.seconds, args.timeout, body)
    finally:
        pool.close()


def cancel_queued(client) -> None:
    while True:
        queued = client.get("/jobs", params={"status": "queued", "limit": 500}).json()
        if not queued:
            return
        for j in queued:
            client.post(f"/jobs/{j['id']}/cancel")


def measure_root(root: Path, args, tmp: Path) -> list[str]:
    env = {"PAINTFARM_PREWARM": "false", "PYTHONDONTWRITEBYTECODE": "1", "PYTHONPATH": str(root)}
    server = Server(tmp / f"data-{abs(hash(root))}", workers=args.workers, root=root, env=env)
    server.start()
    out = []
    try:
        client = server.client()
        note(f"{root}: warming the kernel")
        warm = client.post("/jobs", json={"scene": room(32, 32, spp=2)}).json()
        wait_job(client, warm["id"], timeout=300)
        big = {"scene": room(256, 256, spp=1 << 20), "tile_size": 32}
        jobs = [client.post("/jobs", json=big).json()["id"] for _ in range(SATURATING_JOBS)]
        for j in jobs:
            wait_job(client, j, check=lambda v: v["progress"]["passes_done"] >= STEADY_PASSES,
                     timeout=600)
        body = tmp / "post.json"
        body.write_text(json.dumps({"scene": room(POST_SIZE, POST_SIZE, spp=1)}))
        load = os.getloadavg()[0]
        note(f"{root}: vegeta POST /jobs at {args.rate}/s (load {load:.1f})")
        r = vegeta_attack(args.vegeta, server.url, body, args.rate, args.seconds, args.timeout, {})
        out.append(vegeta_row(r, args.rate) + f" load {load:.1f}")
        print(out[-1], flush=True)
        cancel_queued(client)
        time.sleep(2)
        load = os.getloadavg()[0]
        note(f"{root}: open-loop client POST /jobs at {args.rate}/s (load {load:.1f})")
        r = asyncio.run(post_open_loop(server.port, args, body.read_bytes()))
        out.append(row("POST /jobs (bench/load.py client)", r) + f" load {load:.1f}")
        cancel_queued(client)
        for j in jobs:
            client.post(f"/jobs/{j}/cancel")
    finally:
        server.stop()
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rate", type=int, default=200)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--timeout", type=float, default=10.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--vegeta", default=shutil.which("vegeta") or str(Path.home() / "go/bin/vegeta"))
    ap.add_argument("--root", type=Path, action="append",
                    help="serve the code in this checkout (repeat to compare; default: this one)")
    args = ap.parse_args()
    roots = [r.resolve() for r in (args.root or [ROOT])]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; {args.workers} workers; "
          f"{SATURATING_JOBS} jobs rendering (256x256 room); POST body: the room at "
          f"{POST_SIZE}x{POST_SIZE}, 1 spp; {args.rate}/s for {args.seconds:g} s; "
          f"load average at start {os.getloadavg()[0]:.1f}; {time.strftime('%Y-%m-%d %H:%M')}")
    with tempfile.TemporaryDirectory() as tmp:
        for root in roots:
            print(f"\ncode: {root}\n")
            print("| request | rate (req/s) | achieved | p50 (ms) | p99 (ms) | max (ms) | errors |")
            print("|---|---|---|---|---|---|---|")
            print(measure_root(root, args, Path(tmp))[-1], flush=True)
    print(f"\nload average at the end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
