"""A new job's scene warnings, found off the request path.

The tracer's compile (tracer.compile_scene) is what knows a scene's warnings (a fixed Russian
roulette with infinite variance, degenerate triangles dropped), and it costs milliseconds for
the room and seconds for a big mesh: too much for POST /jobs, which validates, stores and
answers. So a job is accepted with the warnings it came with (none from POST /jobs), and one
thread compiles each new job's scene, in the order they came, and adds what the compile warns
about to the record (saved and announced like any change; nothing is written when there is
nothing to add). A job that starts first gets them from its own compile (service.jobs.runner),
whichever comes first; a warning is never added twice.

Scenes are often sent again unchanged (a viewer's resubmit, a student's retry, a load test):
the warnings of the last SCENE_WARNINGS_CACHE scenes are kept by the digest of their JSON, so
a repeated scene costs a hash, not a compile.
"""
from __future__ import annotations

import queue
import threading
from collections import OrderedDict

from tracer import compile_scene

from service.config import SCENE_WARNINGS_CACHE
from service.jobs.records import SceneText


class SceneWarnings:
    def __init__(self, manager):
        #: The job manager whose jobs are checked: add_warnings, stopping.
        self.manager = manager
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._cache: OrderedDict[str, tuple[str, ...]] = OrderedDict()
        self._cache_lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="scene-warnings", daemon=True)
        self._thread.start()

    def submit(self, job) -> None:
        """Find the job's warnings soon (in the warnings thread)."""
        self._queue.put(job)

    def stop(self) -> None:
        self._queue.put(None)

    def remember(self, scene: SceneText, warnings) -> None:
        """What a compile of this scene warned about (the runner's compile tells it too)."""
        with self._cache_lock:
            key = scene.digest
            self._cache[key] = tuple(warnings)
            self._cache.move_to_end(key)
            while len(self._cache) > SCENE_WARNINGS_CACHE:
                self._cache.popitem(last=False)

    def _known(self, key: str) -> tuple[str, ...] | None:
        with self._cache_lock:
            found = self._cache.get(key)
            if found is not None:
                self._cache.move_to_end(key)
            return found

    def _run(self) -> None:
        while (job := self._queue.get()) is not None:
            if job.warnings_checked or self.manager.stopping:
                continue
            try:
                key = job.record.scene.digest
                found = self._known(key)
                if found is None:  # the model made for this compile is not kept by the job
                    found = compile_scene(job.parse_scene()).warnings
                    self.remember(job.record.scene, found)
            except Exception:  # the job's own compile, when it starts, reports the error
                continue
            try:
                self.manager.add_warnings(job, found)
            except Exception:  # the store is closing (shutdown): the job's start finds them again
                if self.manager.stopping:
                    return
