"""Job lifecycle: the queue, create / cancel / delete, images, restore at start, clean stop.

What runs a started job (passes, landing, stopping rules) is service.jobs.runner; who hears of
changes is service.jobs.changes.

A job renders in passes of growing spp (a 1-spp first pass, so a preview shows fast). Each pass is
split into tiles that continue the film's running sums, so the image is the same bit for bit
however it was split, retried or resumed. After every pass the film and the job record are
persisted (durably, with the film's checksum in the record): a killed service resumes each
unfinished job from its last pass. On start every record's film is checked against its checksum;
a finished job whose film is damaged or gone renders again with the same passes (the image is a
function of the scene and seed: the same bits), or fails with the reason when its scene cannot
be had again (service.jobs.recovery).
"""
from __future__ import annotations

import logging
import threading
import time
import uuid
from dataclasses import InitVar, dataclass, field
from pathlib import Path

import numpy as np

from tracer import (DEFAULT_SCENE, Film, Scene, builtin_scenes, compile_scene, encode_image, load_scene,
                    parse_scene, pass_schedule)
from workers.compiler import KernelCompiler
from tracer.specialise import UNIVERSAL

from service.config import Settings
from service.jobs.changes import ChangeFeed
from service.jobs.records import ACTIVE, FINISHED, JobRecord, JobStatus, SceneText, StopReason
from service.jobs import recovery
from service.jobs.runner import JobRunner, eta_seconds
from service.jobs.scene_warnings import SceneWarnings
from service.jobs.store import Store

log = logging.getLogger("paintfarm")

__all__ = ["ACTIVE", "FINISHED", "Job", "JobConflict", "JobManager", "JobNotFound", "JobStatus",
           "StopReason", "eta_seconds"]


class JobNotFound(KeyError):
    pass


class JobConflict(RuntimeError):
    pass


class CancelFlag:
    """Set once to stop a job; the pass engine polls it (is_set) between tiles. Not a
    threading.Event: nothing waits on it, and an Event is nine objects the garbage collector
    walks for every job the service holds (a flag is one)."""
    __slots__ = ("_set",)

    def __init__(self) -> None:
        self._set = False

    def set(self) -> None:
        self._set = True

    def is_set(self) -> bool:
        return self._set


def scene_of(record: JobRecord) -> Scene:
    """The model of a record's scene, from its text; its files resolve in its scene_dir."""
    data = record.scene.as_dict()
    if record.scene_dir:
        return parse_scene(data, base_dir=Path(record.scene_dir))
    return Scene.model_validate(data)


@dataclass(eq=False)
class Job:
    record: JobRecord
    #: The scene's model, given when the job is made (see keep_scene).
    scene_model: InitVar[Scene]
    #: Keep the model from the start: for a scene with files (they would be read again);
    #: otherwise a queued job holds only its record's scene text and makes the model when it
    #: starts (Job.scene): the models of thousands of queued jobs are what the garbage
    #: collector would walk (service.jobs.records.SceneText).
    keep_scene: InitVar[bool] = True
    cancel: CancelFlag = field(default_factory=CancelFlag)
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
    #: Held to change version and waiters together (service.jobs.changes).
    updated: threading.Lock = field(default_factory=threading.Lock)
    #: (event loop, future) of async watchers (event streams), woken at the next change; a
    #: tuple, replaced whole, so a job nobody watches holds no list.
    waiters: tuple = ()
    #: Whether a compile of the scene has put its warnings into the record
    #: (service.jobs.scene_warnings).
    warnings_checked: bool = False
    #: False from the moment a new job is counted (quotas see it) until its record is committed:
    #: the dispatcher starts only committed jobs.
    admitted: bool = True
    #: The image's width x height, known without the model (the views show progress by it).
    pixels: int = field(init=False)
    _scene: Scene | None = field(init=False, repr=False)

    def __post_init__(self, scene_model: Scene, keep_scene: bool) -> None:
        self.pixels = scene_model.render.width * scene_model.render.height
        self._scene = scene_model if keep_scene else None

    @property
    def scene(self) -> Scene:
        """The scene's model, made from the record's text the first time it is needed (when
        the job starts, or something asks of a finished one) and kept until it finishes."""
        if self._scene is None:
            self._scene = self.parse_scene()
        return self._scene

    def parse_scene(self) -> Scene:
        """The scene's model, kept if there is one, else made afresh from the record's text
        (as a restart does) without keeping it."""
        return self._scene if self._scene is not None else scene_of(self.record)

    def release_scene(self) -> None:
        """Drop the model of a finished job whose scene has no files: the text makes it again."""
        if not self.record.scene_dir:
            self._scene = None

    @property
    def id(self) -> str:
        return self.record.id

    @property
    def status(self) -> JobStatus:
        return self.record.status


def _now() -> float:
    return time.time()


class JobManager:
    """The service's job table: create, restore, list, cancel, delete, images, dispatch and stop.

    About 300 lines, over the house's 250, on purpose: what is left here is the table and the
    order of its locks (admission, then the table, never across the store's commit), which
    must be read in one place to be kept right. Everything that could leave did: rendering a
    started job and its stopping rules (runner.py), telling waiters and listeners
    (changes.py), what a restart finds (recovery.py), warnings found off the request path
    (scene_warnings.py), the views (views.py)."""

    def __init__(self, settings: Settings, backend, store: Store):
        self.settings = settings
        self.backend = backend
        self.store = store
        self._jobs: dict[str, Job] = {}
        self._lock = threading.Lock()
        #: Held from a new job's admission check (quotas) to its entry in the job table, so two
        #: requests cannot both take a caller's last free slot. Not held while the record
        #: commits: commits of jobs that arrive together are grouped (service.jobs.store).
        self._admission = threading.Lock()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._threads: dict[str, threading.Thread] = {}
        self._fairness = 0
        #: Who is told of changes: event streams, batches (service.jobs.changes).
        self.feed = ChangeFeed()
        #: Renders a started job to its end (service.jobs.runner).
        self._runner = JobRunner(self)
        #: Compiles new jobs' scenes for their warnings, off the request path.
        self.scene_warnings = SceneWarnings(self)
        #: Compiles each new feature set's kernel in a process of its own, all at once.
        self.compiler = KernelCompiler(nice=settings.worker_nice,
                                       own_min_samples=settings.own_kernel_min_samples)
        for record in store.load_all():
            self._restore(record)
        self._dispatcher = threading.Thread(target=self._dispatch, name="job-dispatcher", daemon=True)
        self._dispatcher.start()
        if settings.prewarm:
            threading.Thread(target=self._prewarm, name="kernel-prewarm", daemon=True).start()

    def _prewarm(self) -> None:
        # The room first: most course scenes share its features. Then the universal kernel
        # (tracer.specialise.UNIVERSAL), which renders any scene at once while its own kernel
        # compiles, then the other built-in scenes. One compile at a time, and only while no
        # job's compile is waiting, so the prewarm holds at most one compile process and takes
        # no core from a batch's new feature sets.
        names = sorted(builtin_scenes(), key=lambda n: n != DEFAULT_SCENE)
        order = [(names[0], None), (names[0], UNIVERSAL)] + [(n, None) for n in names[1:]]
        for i, (name, variant) in enumerate(order):
            while i and self.compiler.busy() and not self._stopping.is_set():
                time.sleep(0.5)
            if self._stopping.is_set():
                return
            try:
                self.compiler.compile(compile_scene(load_scene(name)), variant)
            except Exception:  # a cache that cannot be written only costs speed later
                pass

    def _restore(self, record: JobRecord) -> None:
        """Bring back a persisted job; an unfinished one resumes from its last persisted pass,
        a finished one whose film is damaged renders again (service.jobs.recovery). A job whose
        files cannot be read fails alone: the service still starts."""
        scene_error = None
        try:
            scene = scene_of(record)
        except Exception as err:
            scene, scene_error = Scene(), f"cannot restore the job's scene: {err}"
        if scene_error is None and record.status in ACTIVE:
            # A job that renders on must read the bytes it was made with (its uploaded or
            # submitted files): a changed file would change the image half-way.
            changed = recovery.scene_files_problem(record)
            if changed:
                scene_error = f"cannot restore the job's scene: {changed}"
        job = Job(record, scene, keep_scene=(scene_error is not None or record.status in ACTIVE
                                       or bool(record.scene_dir)))
        if record.status in ACTIVE:
            record.status = JobStatus.queued
        film, problem = recovery.check_film(record, self.store.film_path(job.id),
                                            None if scene_error else scene)
        job.film = film
        if film is not None and film.passes_done > record.passes_done:
            # The film is written before the record: where the film is a pass ahead, it is right.
            record.spp_done, record.passes_done = film.spp_done, film.passes_done
        if problem is None:
            if scene_error and not (record.status == JobStatus.done and film is not None):
                self._fail_restored(record, scene_error)
        else:
            scene_error = scene_error or recovery.scene_files_problem(record)
            recovery.repair(record, problem, scene_error, self.store.film_path(job.id), log)
        self._jobs[job.id] = job

    @staticmethod
    def _fail_restored(record: JobRecord, error: str) -> None:
        record.status, record.stop_reason, record.error = JobStatus.failed, StopReason.failed, error

    # --- API ------------------------------------------------------------------------------------
    def create(self, scene: Scene, name: str | None, priority: int, tile_size: int | None,
               time_limit_s: float | None, target_error: float | None,
               warnings: list[str] | None, *, owner: str | None = None,
               job_id: str | None = None, scene_dir: str | None = None,
               adaptive: bool | None = None, core_seconds_limit: float | None = None,
               share: str | None = None, admit=None, find_warnings: bool | None = None) -> Job:
        """Queue a job, durably: it returns once the record is committed. job_id: a
        caller-chosen id (batches derive theirs from the batch and the student, so a restart
        never renders a submission twice); an existing id returns that job. warnings: what is
        known to warn about already (the compile's warnings when the caller compiled the
        scene); find_warnings: look for the compile's warnings off the request path
        (service.jobs.scene_warnings); None: when warnings is None. scene_dir: the folder the
        scene's files resolve in, kept so a restart can reload. adaptive: adaptive sampling on
        or off; None: on with a time limit or a target error. core_seconds_limit: a budget of
        the job's own core-seconds (batches); share: the fair-share group of its tasks (None:
        its owner). admit: called (atomically with counting the new job) to refuse it by
        raising, e.g. a quota check that lists the manager's jobs."""
        if find_warnings is None:
            find_warnings = warnings is None
        if job_id is not None:  # known already: no record to build (nor scene files to hash)
            with self._lock:
                if job_id in self._jobs:
                    return self._jobs[job_id]
        spp = scene.render.spp
        now = _now()
        record = JobRecord(
            id=job_id or uuid.uuid4().hex[:16], name=name or scene.name, owner=owner,
            priority=priority, created_at=now, updated_at=now, scene=SceneText(scene.model_dump_json()),
            tile_size=tile_size or self.settings.default_tile_size, time_limit_s=time_limit_s,
            target_error=target_error, adaptive=adaptive, spp_target=spp, passes_total=len(self.pass_schedule(spp)),
            warnings=warnings or [], scene_dir=scene_dir, core_seconds_limit=core_seconds_limit,
            share=share,
            scene_files=recovery.scene_checksums(scene_dir) if scene_dir else {})
        job = Job(record, scene, keep_scene=scene_dir is not None,
                  warnings_checked=not find_warnings, admitted=False)
        with self._admission:
            if job_id is not None:
                with self._lock:
                    if job_id in self._jobs:
                        return self._jobs[job_id]
            if admit is not None:
                admit()
            with self._lock:
                self._jobs[record.id] = job
        try:
            self.store.save(record)
        except BaseException:
            with self._lock:
                self._jobs.pop(record.id, None)
            raise
        job.admitted = True
        if not job.warnings_checked:
            self.scene_warnings.submit(job)
        self._wake.set()
        self._bump()
        return job

    def add_warnings(self, job: Job, warnings, announce: bool = True) -> None:
        """Put a compile's warnings into the job's record (those not there yet); announce:
        save and tell watchers when any was new."""
        with job.lock:
            job.warnings_checked = True
            new = [w for w in warnings if w not in job.record.warnings]
            if new:
                job.record.warnings = [*job.record.warnings, *new]
        if new and announce:
            self.notify(job, persist=True)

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
                self.finish(job, JobStatus.canceled, StopReason.canceled)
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

    # --- changes (service.jobs.changes) -------------------------------------------------------
    def add_listener(self, callback) -> None:
        self.feed.add_listener(callback)

    def remove_listener(self, callback) -> None:
        self.feed.remove_listener(callback)

    async def changed(self, job: Job, version: int, timeout: float) -> int:
        return await self.feed.changed(job, version, timeout)

    def _bump(self) -> None:
        self.feed.bump()

    def shutdown(self, deadline_s: float | None = None) -> None:
        """Stop within deadline_s (settings.stop_deadline_s): no job starts, running ones stop
        after what they landed (each pass is on disk already; the records are saved once more
        under each job's lock, so a pass landing now is kept whole), and compiles are
        abandoned. Unfinished jobs stay queued for the next start."""
        deadline = time.monotonic() + (self.settings.stop_deadline_s if deadline_s is None
                                       else deadline_s)
        self._stopping.set()
        self._wake.set()
        self.scene_warnings.stop()
        running = [job for job in self.list() if job.status == JobStatus.running]
        for job in running:
            job.cancel.set()
        self.compiler.shutdown()  # a job waiting on a compile gets an error and stays queued
        for t in list(self._threads.values()):
            t.join(timeout=max(0.0, deadline - time.monotonic()))
        for job in running:
            if job.lock.acquire(timeout=max(0.0, deadline - time.monotonic())):
                try:
                    self.store.save(job.record)
                except Exception:  # the store is going away: the last landed pass is saved
                    pass
                finally:
                    job.lock.release()

    # --- scheduling -------------------------------------------------------------------------------
    def pass_schedule(self, spp: int) -> list[int]:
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
                queued = sorted((j for j in self._jobs.values()
                                 if j.status == JobStatus.queued and j.admitted),
                                key=lambda j: (-j.record.priority, j.record.created_at))
                started = queued[:max(free, 0)]
                for job in started:
                    job.record.status = JobStatus.running
                    t = threading.Thread(target=self._runner.run, args=(job,), name=f"job-{job.id}",
                                         daemon=True)
                    self._threads[job.id] = t
                    t.start()
            for job in started:
                self.notify(job)  # now running: tell watchers before the kernel compiles

    def notify(self, job: Job, persist: bool = False) -> None:
        job.record.updated_at = _now()
        if persist:
            self.store.save(job.record)
        self.feed.job_changed(job)

    def finish(self, job: Job, status: JobStatus, reason: StopReason, error: str | None = None) -> None:
        rec = job.record
        rec.status, rec.stop_reason, rec.error, rec.finished_at = status, reason, error, _now()
        job.release_scene()
        self.notify(job, persist=True)

    @property
    def stopping(self) -> bool:
        return self._stopping.is_set()

    def next_fairness(self) -> int:
        with self._lock:
            self._fairness += 1
            return self._fairness

