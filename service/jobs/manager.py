"""Job lifecycle: queue, passes of tiles on the backend, progress, stopping rules, cancel, resume.

A job renders in passes of growing spp (a 1-spp first pass, so a preview shows fast). Each pass is
split into tiles that continue the film's running sums, so the image is the same bit for bit
however it was split, retried or resumed. After every pass the film and the job record are
persisted: a killed service resumes each unfinished job from its last pass.
"""
from __future__ import annotations

import asyncio
import math
import threading
import time
import traceback
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tracer import (DEFAULT_SCENE, Film, Scene, builtin_scenes, compile_scene, encode_image, load_scene,
                    parse_scene, pass_schedule, tile_grid)
from workers.compiler import KernelCompiler
from workers.passes import run_passes

from service.config import Settings
from service.jobs.records import ACTIVE, FINISHED, ConvergencePoint, JobRecord, JobStatus, StopReason
from service.jobs.store import Store

__all__ = ["ACTIVE", "FINISHED", "Job", "JobConflict", "JobManager", "JobNotFound", "JobStatus",
           "StopReason", "eta_seconds"]


class JobNotFound(KeyError):
    pass


class JobConflict(RuntimeError):
    pass


@dataclass
class Job:
    record: JobRecord
    scene: Scene
    cancel: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)
    film: Film | None = None
    tiles_done: int = 0
    tiles_total: int = 0
    pass_spp: int = 0         # samples per pixel of the pass in flight
    version: int = 0          # bumps whenever the record or the film changes
    film_version: int = 0     # bumps when a pass lands in the film
    image_cache: dict = field(default_factory=dict)
    #: Held while an image of the job is encoded (not job.lock: a pass landing must not wait
    #: behind an encode, or the pass engine stops handing out tiles for that long).
    encode_lock: threading.Lock = field(default_factory=threading.Lock)
    updated: threading.Condition = field(default_factory=threading.Condition)
    #: (event loop, future) of async watchers (event streams), woken at the next change.
    waiters: list = field(default_factory=list)

    @property
    def id(self) -> str:
        return self.record.id

    @property
    def status(self) -> JobStatus:
        return self.record.status


def _now() -> float:
    return time.time()


def _wake(future: asyncio.Future) -> None:
    if not future.done():
        future.set_result(None)


class JobManager:
    def __init__(self, settings: Settings, backend, store: Store):
        self.settings = settings
        self.backend = backend
        self.store = store
        self._jobs: dict[str, Job] = {}
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._threads: dict[str, threading.Thread] = {}
        self._fairness = 0
        #: Bumps whenever any job changes, appears or goes (the list-wide event stream's clock).
        self.version = 0
        self._listeners: set = set()
        self._listeners_lock = threading.Lock()
        #: Compiles each new feature set's kernel in a process of its own, all at once.
        self.compiler = KernelCompiler(nice=settings.worker_nice)
        for record in store.load_all():
            self._restore(record)
        self._dispatcher = threading.Thread(target=self._dispatch, name="job-dispatcher", daemon=True)
        self._dispatcher.start()
        if settings.prewarm:
            threading.Thread(target=self._prewarm, name="kernel-prewarm", daemon=True).start()

    def _prewarm(self) -> None:
        # The room first: most course scenes share its features. One scene at a time, and only
        # while no job's compile is waiting, so the prewarm holds at most one compile process
        # and takes no core from a batch's new feature sets.
        for i, name in enumerate(sorted(builtin_scenes(), key=lambda n: n != DEFAULT_SCENE)):
            while i and self.compiler.busy() and not self._stopping.is_set():
                time.sleep(0.5)
            if self._stopping.is_set():
                return
            try:
                self.compiler.compile(compile_scene(load_scene(name)))
            except Exception:  # a cache that cannot be written only costs speed later
                pass

    def _restore(self, record: JobRecord) -> None:
        """Bring back a persisted job; an unfinished one resumes from its last persisted pass. A
        job whose files cannot be read fails alone: the service still starts."""
        try:
            scene_dir = record.scene_dir
            job = Job(record, parse_scene(record.scene, base_dir=Path(scene_dir))
                      if scene_dir else Scene.model_validate(record.scene))
        except Exception as err:
            record.status, record.stop_reason = JobStatus.failed, StopReason.failed
            record.error = f"cannot restore the job's scene: {err}"
            job = Job(record, Scene())
        if record.status in ACTIVE:
            record.status = JobStatus.queued
        path = self.store.film_path(job.id)
        if path.exists():
            try:
                job.film = Film.load(path)
                # The film is written before the record: where they differ, the film is right.
                record.spp_done, record.passes_done = job.film.spp_done, job.film.passes_done
            except Exception as err:
                job.film = None
                if record.status == JobStatus.queued:
                    # Start over rather than continue from sums that cannot be read.
                    record.spp_done = record.passes_done = 0
                    record.convergence, record.elapsed_s = [], 0.0
                    record.warnings = [*record.warnings, f"film unreadable ({err}); "
                                       "rendering again from the first pass"]
        self._jobs[job.id] = job

    # --- API ------------------------------------------------------------------------------------
    def create(self, scene: Scene, name: str | None, priority: int, tile_size: int | None,
               time_limit_s: float | None, target_error: float | None, warnings: list[str], *,
               owner: str | None = None, job_id: str | None = None,
               scene_dir: str | None = None, adaptive: bool | None = None) -> Job:
        """Queue a job. job_id: a caller-chosen id (batches derive theirs from the batch and the
        student, so a restart never renders a submission twice); an existing id returns that
        job. scene_dir: the folder the scene's files resolve in, kept so a restart can reload.
        adaptive: adaptive sampling on or off; None: on with a time limit or a target error."""
        if job_id is not None:
            with self._lock:
                if job_id in self._jobs:
                    return self._jobs[job_id]
        spp = scene.render.spp
        now = _now()
        record = JobRecord(
            id=job_id or uuid.uuid4().hex[:16], name=name or scene.name, owner=owner,
            priority=priority, created_at=now, updated_at=now, scene=scene.model_dump(mode="json"),
            tile_size=tile_size or self.settings.default_tile_size, time_limit_s=time_limit_s,
            target_error=target_error, adaptive=adaptive, spp_target=spp, passes_total=len(self._schedule(spp)),
            warnings=warnings, scene_dir=scene_dir)
        job_id = record.id
        job = Job(record, scene)
        with self._lock:
            self._jobs[job_id] = job
        self.store.save(record)
        self._wake.set()
        self._bump()
        return job

    def get(self, job_id: str) -> Job:
        try:
            return self._jobs[job_id]
        except KeyError:
            raise JobNotFound(job_id) from None

    def list(self, status: JobStatus | None = None) -> list[Job]:
        with self._lock:
            jobs = list(self._jobs.values())
        return [j for j in jobs if status is None or j.status == status]

    def cancel(self, job_id: str) -> Job:
        job = self.get(job_id)
        with job.lock:
            if job.status in FINISHED:
                raise JobConflict(f"job {job_id} is already {job.status.value}")
            job.cancel.set()
            if job.status == JobStatus.queued:
                self._finish(job, JobStatus.canceled, StopReason.canceled)
        return job

    def delete(self, job_id: str) -> None:
        job = self.get(job_id)
        if job.status not in FINISHED:
            raise JobConflict(f"job {job_id} is {job.status.value}: cancel it first")
        with self._lock:
            self._jobs.pop(job_id, None)
        self.store.delete(job_id)
        self._bump()

    def image(self, job_id: str, fmt: str, exposure: float) -> tuple[bytes, str, float]:
        """(file bytes, ETag, Last-Modified time) of the job's current image."""
        job = self.get(job_id)
        with job.encode_lock:  # one encode per film version, however many viewers ask
            with job.lock:  # a consistent snapshot; the encode runs without job.lock
                if job.film is None or job.record.passes_done == 0:
                    raise JobConflict(f"job {job_id} has no image yet: its first pass is not done")
                version, image_at = job.film_version, job.record.image_at
                key = (version, fmt, exposure)
                data = job.image_cache.get(key)
                linear = job.film.image() if data is None else None
            if data is None:
                data = encode_image(linear, fmt, exposure)
                job.image_cache = {key: data}
            return data, f'"{job_id}-{version}-{fmt}-{exposure:g}"', image_at

    def linear_image(self, job_id: str) -> tuple[np.ndarray, int, float]:
        """(mean linear radiance as float32, film version, time it landed) of the job's current
        film: what a derived preview (service.jobs.denoise) or a batch's grading starts from."""
        job = self.get(job_id)
        with job.lock:
            if job.film is None or job.record.passes_done == 0:
                raise JobConflict(f"job {job_id} has no image yet: its first pass is not done")
            return job.film.image().astype(np.float32), job.film_version, job.record.image_at

    def film_variance(self, job_id: str) -> tuple[np.ndarray, bool] | None:
        """(per-pixel variance of the mean image, whether the samples are independent), or None
        before the first pass: what a batch tests a student's own render against
        (service.course.bias)."""
        job = self.get(job_id)
        with job.lock:
            if job.film is None or job.record.passes_done == 0:
                return None
            independent = job.scene.render.independent_samples
            return job.film.variance_of_mean(independent).astype(np.float32), independent

    def film_image(self, job_id: str) -> np.ndarray | None:
        """The job's current linear image (H x W x 3 float32), or None before its first pass."""
        try:
            return self.linear_image(job_id)[0]
        except JobConflict:
            return None

    def add_listener(self, callback) -> None:
        """Call `callback()` (from whichever thread made the change) whenever any job changes.
        Callbacks, not a Condition to wait on: an event stream per browser tab must not hold a
        thread of the request pool while it waits."""
        with self._listeners_lock:
            self._listeners.add(callback)

    def remove_listener(self, callback) -> None:
        with self._listeners_lock:
            self._listeners.discard(callback)

    def _bump(self) -> None:
        with self._listeners_lock:
            self.version += 1
            listeners = list(self._listeners)
        for callback in listeners:
            try:
                callback()
            except Exception:  # a watcher's failure must never fail the job that changed
                pass

    def wait_for_change(self, job: Job, version: int, timeout: float) -> int:
        with job.updated:
            job.updated.wait_for(lambda: job.version != version, timeout=timeout)
            return job.version

    async def changed(self, job: Job, version: int, timeout: float) -> int:
        """The job's version once it differs from version, or after timeout: without holding a
        thread, so a hundred event streams cost no more than idle coroutines."""
        loop = asyncio.get_running_loop()
        waiter = (loop, loop.create_future())
        with job.updated:
            if job.version != version:
                return job.version
            job.waiters.append(waiter)
        try:
            await asyncio.wait({waiter[1]}, timeout=timeout)
        finally:
            with job.updated:
                if waiter in job.waiters:
                    job.waiters.remove(waiter)
        return job.version

    def shutdown(self) -> None:
        self._stopping.set()
        self._wake.set()
        for job in self.list():
            if job.status == JobStatus.running:
                job.cancel.set()
        for t in list(self._threads.values()):
            t.join(timeout=10)
        self.compiler.shutdown()

    # --- scheduling -------------------------------------------------------------------------------
    def _schedule(self, spp: int) -> list[int]:
        s = self.settings
        return pass_schedule(spp, s.first_pass_spp, s.pass_growth, s.pass_max_spp)

    def _dispatch(self) -> None:
        while not self._stopping.is_set():
            self._wake.wait(timeout=0.5)
            self._wake.clear()
            with self._lock:
                self._threads = {k: t for k, t in self._threads.items() if t.is_alive()}
                free = self.settings.max_running_jobs - len(self._threads)
                if free <= 0:
                    continue  # every POST wakes us: sort a long queue only when a slot is free
                queued = sorted((j for j in self._jobs.values() if j.status == JobStatus.queued),
                                key=lambda j: (-j.record.priority, j.record.created_at))
                started = queued[:max(free, 0)]
                for job in started:
                    job.record.status = JobStatus.running
                    t = threading.Thread(target=self._run, args=(job,), name=f"job-{job.id}",
                                         daemon=True)
                    self._threads[job.id] = t
                    t.start()
            for job in started:
                self._changed(job)  # now running: tell watchers before the kernel compiles

    def _changed(self, job: Job, persist: bool = False) -> None:
        job.record.updated_at = _now()
        if persist:
            self.store.save(job.record)
        with job.updated:
            job.version += 1
            job.updated.notify_all()
            waiters, job.waiters = job.waiters, []
        for loop, future in waiters:
            try:
                loop.call_soon_threadsafe(_wake, future)
            except RuntimeError:  # that loop is closed: its stream is gone
                pass
        self._bump()

    def _finish(self, job: Job, status: JobStatus, reason: StopReason, error: str | None = None) -> None:
        rec = job.record
        rec.status, rec.stop_reason, rec.error, rec.finished_at = status, reason, error, _now()
        self._changed(job, persist=True)

    def _next_fairness(self) -> int:
        with self._lock:
            self._fairness += 1
            return self._fairness

    # --- one job -------------------------------------------------------------------------------
    def _run(self, job: Job) -> None:
        rec = job.record
        try:
            compiled = compile_scene(job.scene)
            # Compiled once in a compile process (at once with other jobs' new feature sets);
            # the workers load it from the disk cache.
            self.compiler.compile(compiled)
            if job.film is None:
                job.film = Film(compiled.width, compiled.height)
            rec.started_at = rec.started_at or _now()
            self._changed(job, persist=True)
            self._render_passes(job, compiled)
        except Exception as err:  # a job fails alone; the service goes on
            if not self._stopping.is_set():
                detail = str(err) or traceback.format_exc(limit=3)
                self._finish(job, JobStatus.failed, StopReason.failed, f"{type(err).__name__}: {detail}")

    def _render_passes(self, job: Job, compiled) -> None:
        """Render the remaining passes on the shared pool (pipelined: workers.passes)."""
        rec = job.record
        schedule = self._schedule(rec.spp_target)
        job.film.spp_done, job.film.passes_done = rec.spp_done, rec.passes_done
        opened = [rec.passes_done]

        def next_pass_spp(done: int) -> int:
            if done >= rec.spp_target:
                return 0
            n = schedule[min(opened[0], len(schedule) - 1)]
            opened[0] += 1
            return self._fit_time_limit(rec, min(n, rec.spp_target - done))

        def land(results, n: int, seconds: float) -> bool:
            self._land_pass(job, results, n, seconds)
            reason = self._stop_rule(rec)
            if reason:
                self._finish(job, JobStatus.done, reason)
            return reason is not None

        def progress(done: int, total: int, spp: int) -> None:
            if (job.tiles_done, job.tiles_total, job.pass_spp) != (done, total, spp):
                job.tiles_done, job.tiles_total, job.pass_spp = done, total, spp
                self._changed(job)  # wakes event streams only when a tile came back

        canceled = run_passes(
            self.backend, compiled, tile_grid(compiled.width, compiled.height, rec.tile_size),
            job.film, next_pass_spp, land, cancel=job.cancel, progress=progress,
            priority=rec.priority, fairness=self._next_fairness, job_id=job.id,
            share=rec.owner or "", adaptive=rec.samples_adaptively,
            independent_samples=job.scene.render.independent_samples)
        if canceled:
            if not self._stopping.is_set():
                self._finish(job, JobStatus.canceled, StopReason.canceled)
        elif job.status not in FINISHED:
            self._finish(job, JobStatus.done, StopReason.spp)

    def _land_pass(self, job: Job, results, n: int, seconds: float) -> None:
        """Put one whole pass into the film, persist film and record, add a convergence point."""
        rec = job.record
        independent = job.scene.render.independent_samples
        with job.lock:
            film = job.film
            core_seconds = 0.0
            for r in results:
                film.store(r)
                core_seconds += r.seconds
            film.spp_done, film.passes_done = rec.spp_done + n, rec.passes_done + 1
            self.store.job_dir(job.id).mkdir(parents=True, exist_ok=True)
            film.save(self.store.film_path(job.id))
            job.film_version += 1
            rec.spp_done, rec.passes_done = film.spp_done, film.passes_done
            rec.spp_mean = film.mean_spp
            rec.elapsed_s += seconds
            rec.core_seconds += core_seconds
            rec.samples, rec.rays, rec.invalid_samples = film.samples, film.rays, film.invalid
            rec.invalid_sample_records = [list(s) for s in film.invalid_samples]
            rec.image_at = _now()
            rel, rmse = film.estimated_errors(independent)
            finite = math.isfinite(rel)
            rec.convergence.append(ConvergencePoint(
                elapsed_s=round(rec.elapsed_s, 4), spp=rec.spp_done,
                relmse=rel if finite else None, rmse=rmse if finite else None))
        remaining = self._schedule(rec.spp_target)[rec.passes_done:]
        rec.passes_total = rec.passes_done + (len(remaining) if rec.spp_done < rec.spp_target else 0)
        self._changed(job, persist=True)

    @staticmethod
    def _fit_time_limit(rec: JobRecord, n: int) -> int:
        """Shrink the next pass so it ends near the time limit (the image does not depend on how
        samples are split into passes, so this costs nothing in determinism)."""
        limit = rec.time_limit_s
        if not limit or rec.elapsed_s <= 0 or rec.spp_done == 0:
            return n
        spp_per_s = rec.spp_done / rec.elapsed_s
        return max(1, min(n, int((limit - rec.elapsed_s) * spp_per_s)))

    @staticmethod
    def _stop_rule(rec: JobRecord) -> StopReason | None:
        if rec.spp_done >= rec.spp_target:
            return StopReason.spp
        target = rec.target_error
        last = rec.convergence[-1].relmse if rec.convergence else None
        if target is not None and last is not None and last <= target:
            return StopReason.target_error
        if rec.time_limit_s and rec.elapsed_s >= rec.time_limit_s:
            return StopReason.time_limit
        return None


def eta_seconds(job: Job) -> float | None:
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
    return min(etas)
