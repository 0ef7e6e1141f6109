"""A course's batch against its submissions rendered one by one: does batching cost anything?

Makes N submissions (variations of the room: colours, sphere positions and sizes, some asking
for more pixels or samples than the budget), renders each alone on a warm pool of W workers
(workers.farm.render_image: the pure render time), then runs them as one batch through the same
code the service runs (BatchManager over JobManager: validation, progressive passes, persistence
after every pass, per-student outputs, report) and prints batch wall time / sum of alone times.

    .venv/bin/python bench/batch_bench.py [--submissions 30] [--size 256] [--spp 64] [--workers 2]
"""
import argparse
import copy
import json
import os
import platform
import random
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from service.course.batches import BatchManager, BatchOptions, prepare  # noqa: E402
from service.config import Settings  # noqa: E402
from service.jobs.manager import JobManager  # noqa: E402
from service.jobs.store import Store  # noqa: E402
from service.course.submissions import read_submissions  # noqa: E402
from tracer import compile_scene, warm_up  # noqa: E402
from workers import LocalPool  # noqa: E402
from workers.farm import render_image, warm_pool  # noqa: E402


def make_course(folder: Path, n: int, size: int, rng: random.Random) -> None:
    room = json.loads((ROOT / "tracer" / "scenes" / "smallpaint.json").read_text())
    for i in range(n):
        s = copy.deepcopy(room)
        s["name"] = f"student {i}"
        for name in ("red", "green", "blue"):
            s["materials"][name]["albedo"] = [round(rng.uniform(0.05, 0.7), 3) for _ in range(3)]
        for obj in s["objects"][:3]:
            obj["center"][0] = round(obj["center"][0] + rng.uniform(-0.5, 0.5), 3)
            obj["radius"] = round(obj["radius"] * rng.uniform(0.7, 1.3), 3)
        # A third ask for more than the budget: the batch caps them (what students do).
        scale = 2 if i % 3 == 0 else 1
        s["render"] = {"width": size * scale, "height": size * scale, "spp": rng.choice([32, 64, 256])}
        (folder / f"student{i:02d}.json").write_text(json.dumps(s))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--submissions", type=int, default=30)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tile-size", type=int, default=64)
    args = ap.parse_args()
    options = BatchOptions(spp=args.spp, size=f"{args.size}x{args.size}", seed=1)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        course = tmp / "course"
        course.mkdir()
        make_course(course, args.submissions, args.size, random.Random(1))
        settings = Settings.from_env(data_dir=tmp / "state", workers=args.workers, prewarm=False)
        pool = LocalPool(args.workers)
        try:
            subs = read_submissions(course, tmp / "prepared", settings)
            scenes = [compile_scene(prepare(s, options, settings).scene) for s in subs]
            warm_up(scenes[0])
            warm_pool(pool, scenes[0])
            alone = []
            for sc in scenes:
                t0 = time.perf_counter()
                render_image(sc, pool, args.tile_size)
                alone.append(time.perf_counter() - t0)
            store = Store(settings.data_dir)
            jobs = JobManager(settings, pool, store)
            batches = BatchManager(settings, jobs, store)
            t0 = time.perf_counter()
            batch = batches.create(course, options, out_dir=tmp / "out")
            batches.wait(batch.id)
            batches.report_files(batch.id)
            wall = time.perf_counter() - t0
            batches.shutdown()
            jobs.shutdown()
            store.close()
        finally:
            pool.shutdown()
        done = sum(r.status == "done" for r in batch.record.rows)
    out = {"machine": f"{platform.machine()} {os.cpu_count()} cores", "workers": args.workers,
           "submissions": args.submissions, "done": done, "size": args.size, "spp_cap": args.spp,
           "sum_alone_s": round(sum(alone), 2), "batch_wall_s": round(wall, 2),
           "batch_over_alone": round(wall / sum(alone), 3)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
