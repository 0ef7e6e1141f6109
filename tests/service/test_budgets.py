"""Fair time budgets: a batch's time limit is each submission's own core-seconds, so a heavy
classmate changes nothing for the others; a heavy scene's passes are cut into small tasks by a
fixed probe of its rays (never by timing), so its image is the same bits for any worker count.

The scenes are the room's feature set (the kernel variant most tests already compile); the
heavy one has its lamp reflect and no Russian roulette before its max_depth, so its paths run
hundreds of segments."""
import contextlib
import json
import time

import numpy as np

from service.config import Settings
from service.course.batches import BatchManager, BatchOptions
from service.course.report import CSV_COLUMNS, read_csv
from service.jobs.manager import JobManager
from service.jobs.store import Store
from tests.service.conftest import room
from tracer import parse_scene
from workers import LocalPool
from workers.split import SPLIT_TILE_QUANTUM, plan_split

#: The heavy scene's longest path (segments): about 940 rays a sample, 100 times the room's.
HEAVY_DEPTH = 500
#: Ray cap of one task in these tests: small, so a 32x32 heavy image is split into many tasks
#: (the default, 4 million, splits only images hundreds of pixels wide).
TEST_TASK_RAYS = 100_000
#: The budget of core-seconds: the heavy scene needs about 0.15 core-second a sample at 32x32
#: (so it stops at its budget, well before its 16 spp), an ordinary 16x16 room about 0.5 ms
#: (so it reaches its 16 spp with the budget nearly untouched, however slow the machine).
BUDGET_CORE_S = 0.2
SPP = 16


def heavy(w: int, h: int, spp: int) -> dict:
    s = room(w, h, spp)
    s["materials"]["lamp"]["albedo"] = [0.5, 0.5, 0.5]
    s["render"]["max_depth"] = HEAVY_DEPTH
    s["render"]["russian_roulette"] = {"start_depth": HEAVY_DEPTH}
    return s


@contextlib.contextmanager
def service(tmp_path, workers: int = 2):
    settings = Settings(data_dir=tmp_path, workers=workers, prewarm=False,
                        task_max_rays=TEST_TASK_RAYS)
    pool = LocalPool(workers)
    store = Store(tmp_path)
    jobs = JobManager(settings, pool, store)
    batches = BatchManager(settings, jobs, store)
    try:
        yield jobs, batches
    finally:
        batches.shutdown()
        jobs.shutdown()
        pool.shutdown()
        store.close()


def test_the_split_follows_rays_per_sample_alone():
    # The room (9 rays a sample) is not split: its tiles and passes stay as asked.
    s = plan_split(9.0, 256, 256, 64, 64, 4_000_000)
    assert (s.tile_size, s.pass_spp_cap) == (64, None)
    # 1,200 rays a sample: 3,333 pixels a one-sample task -> a side of 57, down to a multiple of
    # the quantum (32, adaptive sampling's block), and 4e6 / (32 * 32 * 1200) = 3.26 -> 3 spp.
    s = plan_split(1200.0, 128, 128, 64, 64, 4_000_000)
    assert (s.tile_size, s.pass_spp_cap) == (32, 3) and s.tile_size % SPLIT_TILE_QUANTUM == 0
    # 5,000 rays a sample: 800 pixels -> a side of 28, below the quantum: kept, one spp a pass.
    assert plan_split(5000.0, 128, 128, 64, 64, 4_000_000).pass_spp_cap == 1
    assert plan_split(5000.0, 128, 128, 64, 64, 4_000_000).tile_size == 28
    # A tile clipped by a small image holds fewer pixels: the pass cap counts those.
    assert plan_split(100.0, 16, 16, 64, 64, 100_000).pass_spp_cap == 100_000 // (256 * 100)
    # Below one quantum the side is what fits (here 4: 16 pixels of 6,000 rays = 96,000).
    assert plan_split(6000.0, 32, 32, 64, 64, 100_000).tile_size == 4
    # Every task of the plan fits the cap.
    for rps in (1.0, 37.0, 900.0, 4100.0, 1e5):
        s = plan_split(rps, 200, 120, 64, 64, 1_000_000)
        n = s.pass_spp_cap or 1
        assert min(s.tile_size, 200) * min(s.tile_size, 120) * n * rps <= 1_000_000 or \
            (s.tile_size == 1 and n == 1)


def _batch(batches, scenes, seed=5):
    b = batches.create(None, BatchOptions(spp=SPP, time_limit_s=BUDGET_CORE_S, seed=seed),
                       scenes=scenes)
    batches.wait(b.id, timeout=600)
    assert b.record.status == "done", b.record.rows
    return b


def test_a_heavy_submission_leaves_the_others_their_budget(tmp_path):
    ordinary = [("ada", room(16, 16, SPP)), ("bo", room(16, 16, SPP))]
    with service(tmp_path / "alone") as (jobs, batches):
        alone = _batch(batches, ordinary)
        alone_images = {r.student: jobs.film_image(r.job_id) for r in alone.record.rows}
    with service(tmp_path / "with") as (jobs, batches):
        b = _batch(batches, [("zed", heavy(32, 32, SPP))] + ordinary)
        rows = {r.student: r for r in b.record.rows}
        images = {s: jobs.film_image(rows[s].job_id) for s in ("ada", "bo")}
        heavy_job = jobs.get(rows["zed"].job_id).record
    # The ordinary ones: the spp they reach alone, exactly, and the same bits.
    for s in ("ada", "bo"):
        assert alone.row(s).spp == SPP and alone.row(s).stop_reason == "spp"
        assert (rows[s].spp, rows[s].stop_reason, rows[s].at_budget) == (SPP, "spp", False)
        assert rows[s].core_seconds < BUDGET_CORE_S and rows[s].budget_core_s == BUDGET_CORE_S
        assert np.array_equal(images[s], alone_images[s])
    # The heavy one: stopped by its own budget, at the pass boundary where its cost (its own
    # core-seconds per spp) reaches it: within a pass or so either way (the tolerance here is
    # loose: the estimate of a pass's cost is timing), having been cut into tasks of at most
    # TEST_TASK_RAYS rays.
    z = rows["zed"]
    assert (z.stop_reason, z.at_budget) == ("core_budget", True) and 1 <= z.spp < SPP
    per_spp = z.core_seconds / z.spp
    assert BUDGET_CORE_S - 2 * per_spp <= z.core_seconds <= BUDGET_CORE_S + 2 * per_spp
    assert heavy_job.split_tile_size < 32 and heavy_job.split_pass_spp is not None
    side = heavy_job.split_tile_size
    assert side * side * heavy_job.split_pass_spp * heavy_job.rays_per_sample <= TEST_TASK_RAYS
    # What each got, in the report and the student's own results.
    out = b.record.out_dir
    report = {r["student"]: r for r in read_csv(f"{out}/report.csv")}
    assert {"core_seconds", "budget_core_s", "at_budget"} <= set(CSV_COLUMNS)
    assert report["zed"]["at_budget"] == "True" and report["ada"]["at_budget"] == "False"
    assert float(report["zed"]["budget_core_s"]) == BUDGET_CORE_S
    assert "budget core-s" in open(f"{out}/index.html", encoding="utf-8").read()
    results = json.loads(open(f"{out}/zed/results.json", encoding="utf-8").read())
    assert f"stopped at its budget of {BUDGET_CORE_S:.4g} core-seconds" in results["output"]


def test_a_heavy_scene_is_split_alike_and_renders_the_same_bits_on_1_and_2_workers(tmp_path):
    results = []
    for workers in (1, 2):
        with service(tmp_path / str(workers), workers) as (jobs, _):
            job = jobs.create(parse_scene(heavy(24, 20, 3)), "heavy", 0, None, None, None, [])
            for _ in range(1200):
                if jobs.get(job.id).status.value in ("done", "failed", "canceled"):
                    break
                time.sleep(0.1)
            rec = jobs.get(job.id).record
            assert rec.status.value == "done", rec.error
            results.append(((rec.split_tile_size, rec.split_pass_spp, rec.rays_per_sample,
                             rec.passes_done), jobs.film_image(job.id)))
    (split1, image1), (split2, image2) = results
    assert split1 == split2 and split1[0] < 24 and split1[3] == 3  # one sample a pass: 3 passes
    assert image1.tobytes() == image2.tobytes()
