"""Fair budgets: does a heavy submission change what its classmates get?

Makes a course of six ordinary submissions (the room, colours varied) and one heavy one (the
room with a reflecting lamp, max_depth 2,500 and no Russian roulette before it: paths of
hundreds of segments, about 1,200 rays a sample against the room's 9), and runs
`paintfarm batch` on it twice, with the heavy one and without, under one budget (default
--spp 16 --size 128x128 --time-limit-s 5 --workers 2). Prints one JSON line per run: wall time, and per submission the spp reached, its stop reason, its render (wall)
seconds and, where the report has them, its core-seconds and whether it stopped at its budget.

--checkout DIR runs another checkout's code (e.g. the main branch: the figures before), with
this script's course and the same venv.

    .venv/bin/python bench/budget_bench.py [--checkout /work/main] [--spp 16] [--size 128]
        [--time-limit-s 5] [--workers 2] [--depth 2500]
"""
import argparse
import copy
import csv
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Ordinary submissions in the course (the measurement's six).
ORDINARY = 6


def make_course(folder: Path, size: int, depth: int, with_heavy: bool) -> None:
    room = json.loads((ROOT / "tracer" / "scenes" / "smallpaint.json").read_text())
    rng = random.Random(1)
    for i in range(ORDINARY):
        s = copy.deepcopy(room)
        for name in ("red", "green", "blue"):
            s["materials"][name]["albedo"] = [round(rng.uniform(0.05, 0.7), 3) for _ in range(3)]
        s["render"] = {"width": size, "height": size, "spp": 64}
        (folder / f"student{i}.json").write_text(json.dumps(s))
    if with_heavy:
        s = copy.deepcopy(room)
        s["materials"]["lamp"]["albedo"] = [0.5, 0.5, 0.5]   # nothing absorbs a path whole
        s["render"] = {"width": size, "height": size, "spp": 64, "max_depth": depth,
                       "russian_roulette": {"start_depth": depth}}
        (folder / "heavy.json").write_text(json.dumps(s))


def run(checkout: Path, course: Path, out: Path, args) -> dict:
    env = dict(os.environ, PYTHONPATH=str(checkout))
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "service.cli", "batch", str(course), "-o", str(out),
                    "--spp", str(args.spp), "--size", f"{args.size}x{args.size}",
                    "--time-limit-s", str(args.time_limit_s), "--workers", str(args.workers),
                    "--quiet"], cwd=checkout, env=env, check=True)
    wall = time.perf_counter() - t0
    with open(out / "report.csv", encoding="utf-8-sig", newline="") as f:
        rows = list(csv.DictReader(f))
    keep = ("spp", "stop_reason", "seconds", "core_seconds", "at_budget")
    return {"wall_s": round(wall, 2), "submissions": {
        r["student"]: {k: r[k] for k in keep if r.get(k) not in (None, "")} for r in rows}}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkout", type=Path, default=ROOT)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--time-limit-s", type=float, default=5.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--depth", type=int, default=2500)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for with_heavy in (True, False):
            course = Path(tmp) / f"course-{with_heavy}"
            course.mkdir()
            make_course(course, args.size, args.depth, with_heavy)
            result = run(args.checkout.resolve(), course, Path(tmp) / f"out-{with_heavy}", args)
            print(json.dumps({"checkout": str(args.checkout), "heavy": with_heavy,
                              "load_avg_1min": round(os.getloadavg()[0], 2), **result}),
                  flush=True)


if __name__ == "__main__":
    main()
