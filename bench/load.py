"""Load benchmark of the HTTP service: open-loop requests while 8 jobs saturate the workers.

Open loop: request i is due at t0 + i / rate and is sent then whether or not earlier ones have
come back; its latency runs from that due time, so a server that falls behind is charged for
the queue it builds (no coordinated omission). Loopback only, bounded in count (rate x
--seconds per step) and time (--timeout per request).

    flock /tmp/paintfarm-bench.lock .venv/bin/python bench/load.py [--seconds 5] [--workers 2]
        [--root DIR]   # serve the code in DIR instead (e.g. an export of another branch)

Prints a Markdown table: p50 / p99 / max latency, achieved rate and errors per endpoint and
rate, the rate where GET /jobs/{id} passes p99 100 ms, and 100 concurrent SSE subscribers.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.service.conftest import Server, room, wait_job  # noqa: E402

#: The rates of the issue's table, and the sweep that looks for the 100 ms p99 capacity.
RATES = (100, 200, 400)
SWEEP = (600, 800, 1200, 1600)
CAPACITY_P99_S = 0.100
SATURATING_JOBS = 8
SSE_SUBSCRIBERS = 100
#: Measure once every job has this many passes (1+2+4+8+16 spp): past the burst of short
#: first passes, which land (and save the film) several times a second.
STEADY_PASSES = 5


class Conn:
    """One keep-alive HTTP/1.1 connection: a client much cheaper than httpx, so that the
    client's own CPU time disturbs the server (on the same two cores) as little as it can."""

    def __init__(self, reader, writer):
        self.reader, self.writer = reader, writer

    async def request(self, method: str, path: str, headers: dict, body: bytes = b"") -> tuple[int, bytes]:
        lines = [f"{method} {path} HTTP/1.1", "Host: 127.0.0.1"]
        lines += [f"{k}: {v}" for k, v in headers.items()]
        if body or method == "POST":
            lines += ["Content-Type: application/json", f"Content-Length: {len(body)}"]
        self.writer.write(("\r\n".join(lines) + "\r\n\r\n").encode() + body)
        head = await self.reader.readuntil(b"\r\n\r\n")
        status = int(head.split(b" ", 2)[1])
        length = 0
        for line in head.split(b"\r\n")[1:]:
            name, _, value = line.partition(b":")
            if name.strip().lower() == b"content-length":
                length = int(value)
        return status, await self.reader.readexactly(length) if length else b""


class Pool:
    def __init__(self, port: int, headers: dict):
        self.port, self.headers, self.idle = port, headers, []

    async def request(self, method: str, path: str, body: bytes = b"") -> tuple[int, bytes]:
        conn = None
        while self.idle and conn is None:
            conn = self.idle.pop()
            if conn.reader.at_eof():  # the server closed it while idle (its keep-alive timeout)
                conn.writer.close()
                conn = None
        if conn is None:
            conn = Conn(*await asyncio.open_connection("127.0.0.1", self.port))
        try:
            result = await conn.request(method, path, self.headers, body)
        except BaseException:
            conn.writer.close()
            raise
        self.idle.append(conn)
        return result

    def close(self) -> None:
        for c in self.idle:
            c.writer.close()
        self.idle.clear()


def percentile(sorted_values: list[float], q: float) -> float:
    if not sorted_values:
        return float("nan")
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]


async def open_loop(pool: Pool, method: str, path: str, rate: float, seconds: float,
                    timeout: float, body: bytes = b"") -> dict:
    n = int(rate * seconds)
    latencies, errors = [], Counter()
    t0 = time.perf_counter() + 0.05

    async def one(i: int) -> None:
        due = t0 + i / rate
        try:
            status, _ = await asyncio.wait_for(pool.request(method, path, body), timeout)
            if status >= 400:
                errors[f"HTTP {status}"] += 1
        except (asyncio.TimeoutError, OSError, asyncio.IncompleteReadError) as err:
            errors[type(err).__name__] += 1
            return
        latencies.append(time.perf_counter() - due)

    tasks = []
    for i in range(n):
        delay = t0 + i / rate - time.perf_counter()
        if delay > 0:
            await asyncio.sleep(delay)
        tasks.append(asyncio.create_task(one(i)))
    await asyncio.gather(*tasks)
    wall = time.perf_counter() - t0
    latencies.sort()
    return {"n": n, "rate": rate, "achieved": len(latencies) / wall, "errors": errors,
            "p50": percentile(latencies, 0.50), "p99": percentile(latencies, 0.99),
            "max": latencies[-1] if latencies else float("nan")}


async def sse_subscribers(port: int, headers: dict, paths: list[str], seconds: float) -> dict:
    """SSE_SUBSCRIBERS streams held open for `seconds`: connected, events received, errors."""
    counts, errors = [0] * SSE_SUBSCRIBERS, 0

    async def subscribe(i: int) -> None:
        nonlocal errors
        try:
            reader, writer = await asyncio.open_connection("127.0.0.1", port)
        except OSError:
            errors += 1
            return
        lines = [f"GET {paths[i % len(paths)]} HTTP/1.1", "Host: 127.0.0.1",
                 *[f"{k}: {v}" for k, v in headers.items()]]
        writer.write(("\r\n".join(lines) + "\r\n\r\n").encode())
        try:
            head = await reader.readuntil(b"\r\n\r\n")
            if b" 200 " not in head.split(b"\r\n")[0]:
                errors += 1
                return
            end = time.perf_counter() + seconds
            while (left := end - time.perf_counter()) > 0:
                line = await asyncio.wait_for(reader.readline(), left)
                if line.startswith(b"event: "):
                    counts[i] += 1
        except asyncio.TimeoutError:
            pass
        except (OSError, asyncio.IncompleteReadError):
            errors += 1
        finally:
            writer.close()

    await asyncio.gather(*(subscribe(i) for i in range(SSE_SUBSCRIBERS)))
    return {"subscribers": SSE_SUBSCRIBERS, "errors": errors, "events": sum(counts),
            "min_events": min(counts)}


def note(text: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


def fmt_ms(s: float) -> str:
    return f"{s * 1000:.1f}"


def row(name: str, r: dict) -> str:
    errors = sum(r["errors"].values())
    kinds = f" ({', '.join(f'{k}: {v}' for k, v in r['errors'].items())})" if errors else ""
    return (f"| {name} | {r['rate']:.0f} | {r['achieved']:.0f} | {fmt_ms(r['p50'])} | "
            f"{fmt_ms(r['p99'])} | {fmt_ms(r['max'])} | {errors}{kinds} |")


async def measure(server: Server, headers: dict, args) -> list[str]:
    import httpx
    client = httpx.Client(base_url=server.url, headers=headers, timeout=60)
    note("warming the kernel")
    warm = client.post("/jobs", json={"scene": room(32, 32, spp=2)}).json()
    wait_job(client, warm["id"], timeout=300)  # kernel compiled and loaded in every worker
    big = {"scene": room(256, 256, spp=1 << 20), "tile_size": 32}
    jobs = [client.post("/jobs", json=big).json()["id"] for _ in range(SATURATING_JOBS)]
    for j in jobs:  # past the first, short passes: the workers are saturated, steadily
        wait_job(client, j, check=lambda v: v["progress"]["passes_done"] >= STEADY_PASSES,
                 timeout=600)
    note(f"{SATURATING_JOBS} jobs rendering")
    target = jobs[0]
    pool = Pool(server.port, headers)
    post_body = json.dumps({"scene": room(64, 64, spp=16)}).encode()
    out = ["| request | rate (req/s) | achieved (req/s) | p50 (ms) | p99 (ms) | max (ms) | errors |",
           "|---|---|---|---|---|---|---|"]
    capacity = None
    try:
        for rate in RATES + SWEEP:
            if rate not in RATES and capacity is not None:
                break  # the sweep goes on only until p99 passes the mark
            note(f"GET /jobs/{{id}} at {rate} req/s")
            pool.close()  # the server closes connections idle for 5 s: start each step afresh
            r = await open_loop(pool, "GET", f"/jobs/{target}", rate, args.seconds, args.timeout)
            out.append(row("GET /jobs/{id}", r))
            if capacity is None and r["p99"] > CAPACITY_P99_S:
                capacity = r
        for rate in RATES:
            note(f"GET image.png at {rate} req/s")
            pool.close()
            out.append(row("GET /jobs/{id}/image.png", await open_loop(
                pool, "GET", f"/jobs/{target}/image.png", rate, args.seconds, args.timeout)))
        for rate in RATES:
            note(f"POST /jobs at {rate} req/s")
            pool.close()
            out.append(row("POST /jobs", await open_loop(
                pool, "POST", "/jobs", rate, args.seconds, args.timeout, post_body)))
            for j in client.get("/jobs", params={"status": "queued", "limit": 500}).json():
                client.post(f"/jobs/{j['id']}/cancel")
        pool.close()
        note(f"{SSE_SUBSCRIBERS} SSE subscribers")
        gets = asyncio.create_task(open_loop(Pool(server.port, headers), "GET", f"/jobs/{target}",
                                             RATES[0], args.seconds, args.timeout))
        sse = await sse_subscribers(server.port, headers, [f"/jobs/{j}/events" for j in jobs],
                                    args.seconds)
        during = await gets
    finally:
        pool.close()
        for j in jobs:
            client.post(f"/jobs/{j}/cancel")
    out.append(row(f"GET /jobs/{{id}} with {SSE_SUBSCRIBERS} SSE subscribers", during))
    out.append("")
    if capacity:
        out.append(f"GET /jobs/{{id}} p99 passes {CAPACITY_P99_S * 1000:.0f} ms at "
                   f"{capacity['rate']:.0f} req/s offered (achieved {capacity['achieved']:.0f}, "
                   f"p99 {fmt_ms(capacity['p99'])} ms).")
    else:
        out.append(f"GET /jobs/{{id}} p99 stays under {CAPACITY_P99_S * 1000:.0f} ms up to "
                   f"{SWEEP[-1]} req/s offered.")
    out.append(f"SSE: {sse['subscribers']} subscribers for {args.seconds:g} s, {sse['errors']} "
               f"errors, {sse['events']} events received (each at least {sse['min_events']}).")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=5.0, help="length of each step")
    ap.add_argument("--timeout", type=float, default=10.0, help="a request slower than this is an error")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--root", type=Path, default=ROOT, help="serve the code in this directory")
    ap.add_argument("--no-token", action="store_true", help="run without tokens (auth off)")
    args = ap.parse_args()
    load = os.getloadavg()  # the machine is shared: say how busy it was
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        headers = {}
        if not args.no_token:
            token = subprocess.run([sys.executable, "-m", "service.cli", "token", "add", "bench",
                                    "--role", "staff", "--data-dir", str(data)], cwd=args.root,
                                   check=True, capture_output=True, text=True).stdout.strip()
            headers = {"Authorization": f"Bearer {token}"}
        server = Server(data, workers=args.workers, root=args.root,
                        env={"PAINTFARM_PREWARM": "false", "PYTHONDONTWRITEBYTECODE": "1"})
        server.start()
        try:
            lines = asyncio.run(measure(server, headers, args))
        finally:
            server.stop()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; {args.workers} workers; "
          f"{SATURATING_JOBS} jobs rendering (256x256 room); code: {args.root}; "
          f"auth {'off' if args.no_token else 'on (staff token)'}; {args.seconds:g} s per step; "
          f"load average at start {load[0]:.1f}, at end {os.getloadavg()[0]:.1f}")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
