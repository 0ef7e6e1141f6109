"""The embedded backend: worker processes on this machine, supervised.

Unlike concurrent.futures.ProcessPoolExecutor, which breaks for good when one worker dies, this
pool notices a dead worker (its process sentinel fires), starts a replacement, and runs the
tile the dead one held again, up to max_attempts times; a tile that kills workers that often
fails alone with WorkerCrashed naming it, and the pool and every other task go on. A worker
stopped by a signal (STOP_SIGNAL_EXITCODES: most often the one that stops the whole service) is
not a crash: its tile runs again elsewhere, and it is replaced after RESPAWN_AFTER_STOP_SIGNAL_S
unless the pool has been shut down by then.

Ordering: a heap keyed by (-priority, share tag, fairness, sequence). The share tag gives each
owner (the `share` a task is submitted under) an equal part of the pool, measured in work
(workers.fairshare); within an owner, callers give each job's tasks an increasing fairness
number, so tasks of equal priority from different jobs interleave and no job starves behind a
big one.

Worker processes run at a lower CPU priority (nice) than the process that owns the pool, so an
API in that process answers promptly while the workers saturate the cores. They die with the
process that owns the pool, however it dies (workers.lifeline), and shutdown() stops them within
lifeline.STOP_GRACE_S even mid-tile (a tile in flight is abandoned: its pass runs again).
"""
from __future__ import annotations

import heapq
import itertools
import os
import signal
import threading
import time
import traceback
from concurrent.futures import Future
from multiprocessing.connection import wait

from . import lifeline
from .fairshare import FairShare
from .task import SceneCache, TileTask, run_tile_task

#: A tile is tried on this many worker processes before its job is failed.
DEFAULT_MAX_ATTEMPTS = 3
#: Seconds a worker stopped by a stop signal waits before it is replaced. A stop signal sent to
#: the whole process group (Ctrl-C in a terminal, `kill -TERM -PGID`, a supervisor stopping the
#: service) reaches the workers and the fork server as it reaches the service: replaced at once,
#: each would start a new fork server (~1 s of CPU) and a worker just before the service shuts
#: the pool down. A stop signal is never a tile's fault, so its tile runs again without counting
#: an attempt.
RESPAWN_AFTER_STOP_SIGNAL_S = 2.0
#: Exit codes of a worker stopped rather than crashed: ended by SIGTERM, SIGINT or SIGHUP
#: (multiprocessing gives -signal number), or one whose fork server went first (the same group
#: signal stopped it; multiprocessing can no longer learn the code and gives
#: lifeline.FORKSERVER_GONE_EXITCODE).
STOP_SIGNAL_EXITCODES = frozenset([*(-s for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)),
                                   *([lifeline.FORKSERVER_GONE_EXITCODE] if lifeline.USE_FORKSERVER
                                     else [])])


class WorkerCrashed(RuntimeError):
    """The task killed every worker process that tried it."""


class TaskFailed(RuntimeError):
    """The task raised an exception in the worker; the message holds its traceback."""


def _worker_main(conn, nice: int = 0) -> None:
    if nice:
        # Renders saturate the cores; a lower priority leaves the API and the pass engine (in
        # the parent) the CPU they need to answer at once, at no cost to throughput when idle.
        try:
            os.nice(nice)
        except OSError:  # not permitted here: run at the same priority
            pass
    scenes = SceneCache()
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        try:
            full = scenes.resolve(task)
            if full is None:  # dropped from this worker's cache: ask for the whole task
                conn.send(("missing", None))
                continue
            conn.send(("ok", run_tile_task(full)))
        except Exception:  # report, never die of a task's error
            conn.send(("error", traceback.format_exc()))


class _Worker:
    def __init__(self, ctx, nice: int = 0):
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_worker_main, args=(child, nice), daemon=True)
        self.process.start()
        child.close()
        self.job = None  # (future, task, attempts) while busy
        self.scenes: set[str] = set()  # keys of the scenes sent to this process whole
        self.respawn_at: float | None = None  # dead by a stop signal: replaced at this time


class LocalPool:
    def __init__(self, workers: int, max_attempts: int = DEFAULT_MAX_ATTEMPTS,
                 ship_scenes_once: bool = True, nice: int = 0):
        """ship_scenes_once: send each compiled scene to a worker once and then refer to it by
        key (False sends it with every tile, as before; for measuring the difference). nice:
        added to each worker process's niceness (0 to 19: lower CPU priority), so the API stays
        responsive while they render."""
        if workers < 1:
            raise ValueError("workers: must be >= 1")
        if not 0 <= nice <= 19:
            raise ValueError("nice: must be between 0 and 19")
        self._ship_once = ship_scenes_once
        self._nice = nice
        self._share = FairShare()
        # Forked by a fork server (no fork of a threaded server process), dying with this one.
        self._ctx = lifeline.context()
        self._max_attempts = max_attempts
        self._lock = threading.Lock()
        self._queue: list = []
        self._seq = itertools.count()
        self._wake_r, self._wake_w = self._ctx.Pipe(duplex=False)
        self._closed = False
        self._workers = [_Worker(self._ctx, nice) for _ in range(workers)]
        self.crashes = 0
        self._thread = threading.Thread(target=self._supervise, name="pool-supervisor", daemon=True)
        self._thread.start()

    # --- public ----------------------------------------------------------------------------
    name = "local"

    @property
    def size(self) -> int:
        return len(self._workers)

    def pids(self) -> list[int]:
        return [w.process.pid for w in self._workers]

    def submit(self, task: TileTask, priority: int = 0, fairness: int = 0, share: str = "") -> Future:
        """Queue a task; share names its owner for the fair share (one owner by default)."""
        future: Future = Future()
        tag = self._share.tag(share, task.work)
        with self._lock:
            if self._closed:
                raise RuntimeError("pool is shut down")
            heapq.heappush(self._queue, ((-priority, tag, fairness, next(self._seq)), future, task, 0))
        self._wake()
        return future

    def shutdown(self, grace_s: float = lifeline.STOP_GRACE_S) -> None:
        """Cancel what is queued, ask every worker to stop, and kill those still busy after
        grace_s (a long tile is abandoned, never waited for)."""
        with self._lock:
            self._closed = True
            queued, self._queue = self._queue, []
        for _, future, _, _ in queued:
            future.cancel()
        self._wake()
        self._thread.join(timeout=grace_s)
        for w in self._workers:
            try:
                w.conn.send(None)
            except OSError:
                pass
        # Idle workers first, briefly (lifeline.IDLE_STOP_GRACE_S says why), then the busy ones.
        idle = [w.process for w in self._workers if w.job is None]
        lifeline.stop_processes(idle, min(grace_s, lifeline.IDLE_STOP_GRACE_S))
        lifeline.stop_processes([w.process for w in self._workers if w.job is not None], grace_s)

    # --- supervisor --------------------------------------------------------------------------
    def _wake(self) -> None:
        try:
            self._wake_w.send_bytes(b"x")
        except OSError:
            pass

    def _dispatch(self) -> None:
        with self._lock:
            for w in self._workers:
                if w.job is not None or w.respawn_at is not None:
                    continue
                while self._queue:
                    key, future, task, attempts = heapq.heappop(self._queue)
                    # A retried task's future is running already; a cancelled one is skipped.
                    if future.running() or future.set_running_or_notify_cancel():
                        self._share.started(key[1])
                        w.job = (key, future, task, attempts)
                        self._send(w, task)
                        break
                if not self._queue:
                    break

    def _send(self, w: _Worker, task: TileTask, whole: bool = False) -> None:
        key = task.scene.key
        if self._ship_once and key and key in w.scenes and not whole:
            w.conn.send(task.by_reference())
        else:
            w.conn.send(task)
            w.scenes.add(key)

    def _finish(self, w: _Worker) -> None:
        try:
            status, payload = w.conn.recv()
        except (EOFError, OSError):
            return  # the process died mid-send: its sentinel handles it
        _, future, task, _ = w.job
        if status == "missing":
            self._send(w, task, whole=True)
            return
        w.job = None
        if status == "ok":
            future.set_result(payload)
        else:
            future.set_exception(TaskFailed(payload))

    def _replace(self, i: int) -> None:
        dead = self._workers[i]
        signalled = dead.process.exitcode in STOP_SIGNAL_EXITCODES
        if signalled and dead.respawn_at is None:
            dead.respawn_at = time.monotonic() + RESPAWN_AFTER_STOP_SIGNAL_S
            dead.conn.close()
            if dead.job is not None:  # run it again on a live worker, ahead of newer work
                with self._lock:
                    heapq.heappush(self._queue, dead.job)
                dead.job = None
            return
        if dead.respawn_at is not None:
            if time.monotonic() < dead.respawn_at:
                return
            self._workers[i] = _Worker(self._ctx, self._nice)
            return
        self.crashes += 1
        dead.conn.close()
        self._workers[i] = _Worker(self._ctx, self._nice)
        if dead.job is None:
            return
        key, future, task, attempts = dead.job
        attempts += 1
        if attempts >= self._max_attempts:
            future.set_exception(WorkerCrashed(
                f"{task.describe()} killed {attempts} worker processes "
                f"(exit code {dead.process.exitcode}); giving up on it"))
        else:
            with self._lock:  # run it again, ahead of newer work
                heapq.heappush(self._queue, (key, future, task, attempts))

    def _supervise(self) -> None:
        while True:
            try:
                if not self._supervise_once():
                    return
            except Exception:  # keep supervising: one bad event must not strand every task
                traceback.print_exc()

    def _supervise_once(self) -> bool:
        """Hand out tasks, collect results, replace dead workers; False once shut down."""
        with self._lock:
            if self._closed:
                for w in self._workers:
                    if w.job is not None and not w.job[1].done():
                        w.job[1].set_exception(RuntimeError("the worker pool was shut down"))
                return False
        self._dispatch()
        waitables = {self._wake_r: None}
        timeout = 1.0
        for i, w in enumerate(self._workers):
            if w.respawn_at is not None:  # dead already: woken in time to replace it
                timeout = min(timeout, max(0.0, w.respawn_at - time.monotonic()))
                continue
            waitables[w.process.sentinel] = ("dead", i)
            if w.job is not None:
                waitables[w.conn] = ("result", i)
        for ready in wait(list(waitables), timeout=timeout):
            what = waitables[ready]
            if what is None:
                while self._wake_r.poll():
                    self._wake_r.recv_bytes()
            elif what[0] == "result":
                self._finish(self._workers[what[1]])
        for i, w in enumerate(self._workers):
            if not w.process.is_alive():
                try:
                    if w.job is not None and w.conn.poll():
                        self._finish(w)  # it finished its tile, then died
                except (EOFError, OSError):
                    pass
                self._replace(i)
        return True
