"""Rendering one job to its end, and the rules that stop it.

JobRunner.run is the body of a job's thread (the manager starts it): compile the scene's kernel
in a compile process (rendering on the universal kernel meanwhile, where it is compiled), then
render passes on the shared pool (pipelined: workers.passes), land
each whole pass in the film, persist film and record, and stop by the first rule that holds:
spp reached, target error met, time limit spent, core-second budget spent. Before the first
pass, the scene is probed once (workers.split) to cut heavy scenes' passes into tasks of about a
core-second: smaller tiles, fewer samples per pass. The budget rules and the ETA are plain
functions of the record, so they can be read and tested without a running job.
"""
from __future__ import annotations

import math
import time
import traceback
from concurrent.futures import ThreadPoolExecutor

from tracer import Film, compile_scene, pass_schedule, tile_grid
from workers.passes import run_passes
from workers.split import probe_split

from service.jobs.records import FINISHED, ConvergencePoint, JobRecord, JobStatus, StopReason


def _now() -> float:
    return time.time()


class JobRunner:
    def __init__(self, manager):
        #: The job manager whose job this runs: its store, backend, compiler, pass schedule and
        #: change notifications.
        self.manager = manager
        #: Writes landed films beside the error estimate (_land_pass): one thread per job
        #: that may run at once, so one job's write never waits behind another's.
        self._film_writer = ThreadPoolExecutor(max(1, manager.settings.max_running_jobs),
                                               thread_name_prefix="film-writer")

    def run(self, job) -> None:
        """In the job's own thread: compile, render the passes, stop by the rules."""
        rec = job.record
        try:
            compiled = compile_scene(job.scene)
            # Saved just below, with started_at: no write of its own.
            self.manager.add_warnings(job, compiled.warnings, announce=False)
            self.manager.scene_warnings.remember(rec.scene, compiled.warnings)
            # Compiled once in a compile process (at once with other jobs' new feature sets);
            # the workers load it from the disk cache. Until then the universal kernel renders
            # the job, where it is compiled: the same bits; a short job stays on it
            # (workers.compiler.renderable).
            self.manager.compiler.renderable(
                compiled, compiled.width * compiled.height * rec.spp_target)
            if job.film is None:
                job.film = Film(compiled.width, compiled.height)
            rec.started_at = rec.started_at or _now()
            if rec.split_tile_size is None and rec.passes_done:
                # A film begun before jobs were split: continue it with the tiles it began with.
                rec.split_tile_size = rec.tile_size
            elif rec.split_tile_size is None:
                self._probe(job, compiled)
            self.manager.notify(job, persist=True)
            self._render_passes(job, compiled)
        except Exception as err:  # a job fails alone; the service goes on
            if not self.manager.stopping:
                detail = str(err) or traceback.format_exc(limit=3)
                self.manager.finish(job, JobStatus.failed, StopReason.failed, f"{type(err).__name__}: {detail}")

    def _probe(self, job, compiled) -> None:
        """Split the job's passes by the scene's cost (workers.split); kept in the record."""
        rec = job.record
        s = self.manager.settings
        split = probe_split(self.manager.backend, compiled, rec.tile_size, s.pass_max_spp,
                            s.task_max_rays, priority=rec.priority,
                            fairness=self.manager.next_fairness(), share=self._share(rec),
                            job_id=job.id, cancel=job.cancel)
        if split is None:  # canceled or stopping: the passes below end at once, unsplit
            return
        with job.lock:
            rec.split_tile_size, rec.split_pass_spp = split.tile_size, split.pass_spp_cap
            rec.rays_per_sample = split.rays_per_sample
            rec.cpu_us_per_sample = split.cpu_us_per_sample
            rec.core_seconds += split.probe_cpu_seconds
            rec.passes_total = len(self.schedule(rec))

    @staticmethod
    def _share(rec: JobRecord) -> str:
        return rec.share if rec.share is not None else (rec.owner or "")

    def schedule(self, rec: JobRecord) -> list[int]:
        """The job's pass sizes: the service's schedule with the split's cap on a pass."""
        s = self.manager.settings
        largest = min(s.pass_max_spp, rec.split_pass_spp or s.pass_max_spp)
        return pass_schedule(rec.spp_target, s.first_pass_spp, s.pass_growth, largest)

    def _render_passes(self, job, compiled) -> None:
        """Render the remaining passes on the shared pool (pipelined: workers.passes)."""
        rec = job.record
        schedule = self.schedule(rec)
        job.film.spp_done, job.film.passes_done = rec.spp_done, rec.passes_done
        opened = [rec.passes_done]
        budget_spent = [False]

        def next_pass_spp(done: int) -> int:
            if rec.replay_spp:  # rendering a lost film again: its passes exactly
                i = opened[0]
                if i >= len(rec.replay_spp):
                    return 0
                opened[0] += 1
                return rec.replay_spp[i] - (rec.replay_spp[i - 1] if i else 0)
            if done >= rec.spp_target:
                return 0
            n = schedule[min(opened[0], len(schedule) - 1)]
            n = fit_time_limit(rec, min(n, rec.spp_target - done))
            n = fit_core_budget(rec, n, done, job.pixels)
            if n == 0:  # the passes open already spend the budget: stop once they land
                budget_spent[0] = True
                return 0
            opened[0] += 1
            return n

        def land(results, n: int, seconds: float) -> bool:
            self._land_pass(job, results, n, seconds)
            if rec.replay_spp:
                if rec.passes_done < len(rec.replay_spp):
                    return False
                reason, rec.replay_spp, rec.replay_stop = rec.replay_stop or StopReason.spp, [], None
                self.manager.finish(job, JobStatus.done, reason)
                return True
            reason = stop_rule(rec)
            if reason:
                self.manager.finish(job, JobStatus.done, reason)
            return reason is not None

        def progress(done: int, total: int, spp: int) -> None:
            if (job.tiles_done, job.tiles_total, job.pass_spp) != (done, total, spp):
                job.tiles_done, job.tiles_total, job.pass_spp = done, total, spp
                self.manager.notify(job)  # wakes event streams only when a tile came back

        tile_size = rec.split_tile_size or rec.tile_size
        canceled = run_passes(
            self.manager.backend, compiled, tile_grid(compiled.width, compiled.height, tile_size),
            job.film, next_pass_spp, land, cancel=job.cancel, progress=progress,
            priority=rec.priority, fairness=self.manager.next_fairness, job_id=job.id,
            share=self._share(rec), adaptive=rec.samples_adaptively,
            independent_samples=job.scene.render.independent_samples,
            work_per_sample=rec.cpu_us_per_sample, on_result=self._counter(job))
        if canceled:
            if not self.manager.stopping:
                self.manager.finish(job, JobStatus.canceled, StopReason.canceled)
        elif job.status not in FINISHED:
            self.manager.finish(job, JobStatus.done,
                                StopReason.core_budget if budget_spent[0] else StopReason.spp)

    @staticmethod
    def _counter(job):
        """on_result for run_passes: every tile's CPU time into the job's core-seconds as it
        comes back (a pass cut short by a stop cost the pool too)."""
        def count(result) -> None:
            with job.lock:
                job.record.core_seconds += result.cpu_seconds
        return count

    def _land_pass(self, job, results, n: int, seconds: float) -> None:
        """Put one whole pass into the film, persist film and record, add a convergence point."""
        rec = job.record
        independent = job.scene.render.independent_samples
        with job.lock:
            film = job.film
            for r in results:
                film.store(r)
            film.spp_done, film.passes_done = rec.spp_done + n, rec.passes_done + 1
            self.manager.store.job_dir(job.id).mkdir(parents=True, exist_ok=True)
            # The film's write (mostly fsync and hashing, which release the GIL) overlaps the
            # error estimate (numpy): the pass engine waits for the longer of the two, not
            # their sum, before it hands the parked tiles their next pass. Both only read the
            # film; the record is saved after both, so it still points at a film on disk.
            saving = self._film_writer.submit(film.save, self.manager.store.film_path(job.id))
            try:
                rel, rmse = film.estimated_errors(independent)
            finally:
                rec.film_sha256 = saving.result()
            job.film_version += 1
            rec.spp_done, rec.passes_done = film.spp_done, film.passes_done
            rec.spp_mean = film.mean_spp
            rec.elapsed_s += seconds
            rec.samples, rec.rays, rec.invalid_samples = film.samples, film.rays, film.invalid
            rec.invalid_sample_records = [list(s) for s in film.invalid_samples]
            rec.image_at = _now()
            finite = math.isfinite(rel)
            rec.convergence.append(ConvergencePoint(
                elapsed_s=round(rec.elapsed_s, 4), spp=rec.spp_done,
                relmse=rel if finite else None, rmse=rmse if finite else None))
        remaining = self.schedule(rec)[rec.passes_done:]
        rec.passes_total = rec.passes_done + (len(remaining) if rec.spp_done < rec.spp_target else 0)
        self.manager.notify(job, persist=True)


def fit_time_limit(rec: JobRecord, n: int) -> int:
    """Shrink the next pass so it ends near the time limit (the image does not depend on how
    samples are split into passes, so this costs nothing in determinism)."""
    limit = rec.time_limit_s
    if not limit or rec.elapsed_s <= 0 or rec.spp_done == 0:
        return n
    spp_per_s = rec.spp_done / rec.elapsed_s
    return max(1, min(n, int((limit - rec.elapsed_s) * spp_per_s)))

def fit_core_budget(rec: JobRecord, n: int, opened_spp: int, pixels: int) -> int:
    """The next pass's spp under a core-second budget: n, shrunk to what the budget has left
    once the passes opened so far (opened_spp, landed or in flight) are paid for, to the
    nearest whole spp; 0 when that is none (open no more). A pass costs the job's own core-seconds per spp so far,
    or before any pass landed the probe's CPU time per sample (timing, like fit_time_limit:
    where a budget stops depends on it)."""
    limit = rec.core_seconds_limit
    if not limit:
        return n
    if rec.spp_done > 0 and rec.core_seconds > 0:
        per_spp = rec.core_seconds / rec.spp_done
    elif rec.cpu_us_per_sample:
        per_spp = rec.cpu_us_per_sample * pixels * 1e-6
    else:
        return n
    # Tiles of passes in flight that came back are in core_seconds already: the estimate of
    # what is committed leans high, so a budget is passed by less, never more, for it.
    committed = rec.core_seconds + max(0, opened_spp - rec.spp_done) * per_spp
    # Passes of whole spp: end at the boundary nearest the budget (within half a pass's
    # estimated cost either way), and always render one pass (an image).
    left = int((limit - committed) / per_spp + 0.5) if committed < limit else 0
    if left <= 0:
        return 0 if opened_spp > 0 else 1
    return min(n, left)


def stop_rule(rec: JobRecord) -> StopReason | None:
    """Why the job stops now (spp reached, target error met, time limit or core-second budget
    spent), or None."""
    if rec.spp_done >= rec.spp_target:
        return StopReason.spp
    target = rec.target_error
    last = rec.convergence[-1].relmse if rec.convergence else None
    if target is not None and last is not None and last <= target:
        return StopReason.target_error
    if rec.time_limit_s and rec.elapsed_s >= rec.time_limit_s:
        return StopReason.time_limit
    if rec.core_seconds_limit and rec.core_seconds >= rec.core_seconds_limit:
        return StopReason.core_budget
    return None


def eta_seconds(job) -> float | None:
    """Time to the first stopping rule, predicted from the convergence curve: samples per second
    so far, and error falling as 1/spp."""
    rec = job.record
    if job.status in FINISHED:
        return 0.0
    if rec.spp_done == 0 or rec.elapsed_s <= 0:
        return None
    rate = rec.spp_done / rec.elapsed_s
    etas = [(rec.spp_target - rec.spp_done) / rate]
    last = rec.convergence[-1].relmse if rec.convergence else None
    if rec.target_error and last:
        etas.append(max(0.0, rec.spp_done * (last / rec.target_error - 1.0)) / rate)
    if rec.time_limit_s:
        etas.append(max(0.0, rec.time_limit_s - rec.elapsed_s))
    if rec.core_seconds_limit and rec.core_seconds > 0:
        # Core-seconds accrue at the job's own rate so far, per second of its render time.
        rate_core = rec.core_seconds / rec.elapsed_s
        etas.append(max(0.0, rec.core_seconds_limit - rec.core_seconds) / rate_core)
    return min(etas)
