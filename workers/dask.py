"""Scale-out backend: the same tile tasks on a Dask distributed cluster.

Dask already reschedules the tasks of a worker that dies (up to distributed.scheduler.
allowed-failures times, then KilledWorker); this adapter turns its futures into
concurrent.futures ones so the job manager treats both backends alike.
"""
from __future__ import annotations

import dataclasses
import threading
from collections import OrderedDict
from concurrent.futures import Future

from distributed import Client

from .local import WorkerCrashed
from .task import SCENE_CACHE_SIZE, TileTask, run_tile_task


def run_tile_task_on(task: TileTask, scene) -> object:
    """run_tile_task with the scene passed separately: Dask hands each worker a scattered
    scene once and keeps it in the worker's memory, so only the small task travels per tile."""
    return run_tile_task(dataclasses.replace(task, scene=scene))


#: Fairness numbers stay below this, so they never outrank a priority step.
FAIRNESS_SPAN = 10**12


class DaskPool:
    name = "dask"
    #: Dask's nannies restart dead workers themselves; the service does not count them.
    crashes = 0

    def __init__(self, address: str, timeout: float = 30.0):
        self.client = Client(address, timeout=timeout, set_as_default=False)
        self._scenes: OrderedDict[str, object] = OrderedDict()  # scene key -> scattered future
        self._scenes_lock = threading.Lock()

    def _scattered(self, scene):
        with self._scenes_lock:
            future = self._scenes.get(scene.key)
            if future is None:
                # On every worker: a replica survives the death of any one of them.
                future = self.client.scatter(scene, hash=False, broadcast=True)
                self._scenes[scene.key] = future
                while len(self._scenes) > SCENE_CACHE_SIZE:
                    self._scenes.popitem(last=False)  # tasks that use it still hold it
            self._scenes.move_to_end(scene.key)
            return future

    @property
    def size(self) -> int:
        workers = self.client.scheduler_info(n_workers=-1)["workers"].values()
        return sum(w.get("nthreads", 1) for w in workers) or 1

    def pids(self) -> list[int]:
        return sorted(self.client.run(__import__("os").getpid).values())

    def submit(self, task: TileTask, priority: int = 0, fairness: int = 0, share: str = "") -> Future:
        # Dask runs higher priority numbers first: rank by priority, then by fairness (lower
        # first), as the local pool does. Its priorities are fixed at submission and the
        # scheduler does not say when a task starts, so the owners' fair share (share) is the
        # local pool's alone; here tasks of all owners interleave by submission order.
        dask_future = self.client.submit(run_tile_task_on, task.by_reference(),
                                         self._scattered(task.scene), pure=False,
                                         priority=priority * FAIRNESS_SPAN - fairness)
        out: Future = Future()

        def done(f) -> None:
            if not out.set_running_or_notify_cancel():
                return
            try:
                out.set_result(f.result())
            except Exception as err:
                if type(err).__name__ == "KilledWorker":
                    out.set_exception(WorkerCrashed(f"{task.describe()} killed the Dask workers "
                                                    f"that ran it: {err}"))
                else:
                    out.set_exception(err)

        dask_future.add_done_callback(done)
        out.add_done_callback(lambda o: dask_future.cancel() if o.cancelled() else None)
        return out

    def shutdown(self) -> None:
        self.client.close()
