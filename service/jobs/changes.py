"""Who hears that a job changed: event streams (coroutines) that wait on one job without
holding a thread, and listeners of every change (the list-wide stream,
batches watching their jobs)."""
from __future__ import annotations

import asyncio
import threading


def _wake(future: asyncio.Future) -> None:
    if not future.done():
        future.set_result(None)


class ChangeFeed:
    def __init__(self):
        #: Bumps whenever any job changes, appears or goes (the list-wide event stream's clock).
        self.version = 0
        self._listeners: set = set()
        self._listeners_lock = threading.Lock()

    def add_listener(self, callback) -> None:
        """Call `callback()` (from whichever thread made the change) whenever any job changes.
        Callbacks, not a Condition to wait on: an event stream per browser tab must not hold a
        thread of the request pool while it waits."""
        with self._listeners_lock:
            self._listeners.add(callback)

    def remove_listener(self, callback) -> None:
        with self._listeners_lock:
            self._listeners.discard(callback)

    def bump(self) -> None:
        """Something changed (a job appeared, went, or changed): tell every listener."""
        with self._listeners_lock:
            self.version += 1
            listeners = list(self._listeners)
        for callback in listeners:
            try:
                callback()
            except Exception:  # a watcher's failure must never fail the job that changed
                pass

    def job_changed(self, job) -> None:
        """The job's record or film changed: wake whoever waits on it, then every listener."""
        with job.updated:
            job.version += 1
            waiters, job.waiters = job.waiters, ()
        for loop, future in waiters:
            try:
                loop.call_soon_threadsafe(_wake, future)
            except RuntimeError:  # that loop is closed: its stream is gone
                pass
        self.bump()

    async def changed(self, job, version: int, timeout: float) -> int:
        """The job's version once it differs from version, or after timeout: without holding a
        thread, so a hundred event streams cost no more than idle coroutines."""
        loop = asyncio.get_running_loop()
        waiter = (loop, loop.create_future())
        with job.updated:
            if job.version != version:
                return job.version
            job.waiters = (*job.waiters, waiter)
        try:
            await asyncio.wait({waiter[1]}, timeout=timeout)
        finally:
            with job.updated:
                job.waiters = tuple(w for w in job.waiters if w is not waiter)
        return job.version
