"""The pass engine alone (no service, no HTTP): the service's pass schedule at a few tile sizes
against one pass at the bench's tile size, on one worker pool, alternating, medians.

    flock /tmp/paintfarm-bench.lock .venv/bin/python bench/pass_overhead.py [--repeats 3]
"""
import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tracer import compile_scene, load_scene, parse_scene, pass_schedule, warm_up  # noqa: E402
from workers import LocalPool  # noqa: E402
from workers.farm import render_progressive, warm_pool  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    data = load_scene("smallpaint.json").model_dump(mode="json")
    data["render"].update(width=args.size, height=args.size, spp=args.spp)
    compiled = compile_scene(parse_scene(data))
    warm_up(compiled)
    schedule = pass_schedule(args.spp)
    cases = {"1 pass, tile 32 (the bench)": (32, [args.spp])}
    for tile in (32, 64, 128):
        cases[f"passes {schedule}, tile {tile}"] = (tile, schedule)
    rates = {k: [] for k in cases}
    pool = LocalPool(args.workers)
    try:
        warm_pool(pool, compiled)
        for _ in range(args.repeats):
            for name, (tile, passes) in cases.items():
                t0 = time.perf_counter()
                render_progressive(compiled, pool, tile, passes)
                rates[name].append(args.size * args.size * args.spp / (time.perf_counter() - t0))
    finally:
        pool.shutdown()
    base = statistics.median(rates["1 pass, tile 32 (the bench)"])
    for name, r in rates.items():
        print(f"{name:40s} {statistics.median(r):12,.0f} samples/s  {statistics.median(r) / base:.3f}")


if __name__ == "__main__":
    main()
