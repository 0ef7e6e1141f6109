"""Kernel compiles in a small pool of their own processes, all at once.

Numba compiles a kernel holding the GIL, and tracer.specialise compiles one variant at a time
per process: compiled in the service process, a batch of six feature sets waited for six
compiles end to end before its last first image. Here every distinct feature set is compiled
in a process of this pool as soon as a job asks for it; a job whose feature set is compiling
already waits on that same compile, and one whose kernel is on disk already (this session or
an earlier one: specialise.kernel_ready) does not wait for a compile process at all. A compile
leaves the kernel in the disk cache (tracer.cache), where the render workers load it, so every
job still runs on the one kernel of its feature set.

The processes run at the render workers' lower CPU priority (nice), so the API stays responsive
while they compile; they die with the process that owns the pool (workers.lifeline), and
shutdown() kills them at once, mid-compile too (an abandoned compile leaves nothing in the disk
cache, which writes atomically: the next start compiles it again); they stay up between compiles, so the helpers every variant shares
(kernels.jit.shared_kernel) are loaded once per process.

Where the universal kernel is compiled (tracer.specialise.UNIVERSAL: `paintfarm warm`, the
service's prewarm), a job does not wait for its own compile at all (renderable): the universal
kernel renders it, the same bits, until its own is on disk, and a short job never compiles its
own (own_min_samples: the universal kernel runs at ~0.9x, so a compile of 20-85 s repays itself
only over minutes of rendering).
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from . import lifeline
from tracer import CompiledScene, Features, warm_up
from tracer.specialise import (UNIVERSAL, kernel_features, kernel_ready, rendering_variant,
                               universal_first)


def _lower_priority(nice: int) -> None:
    if nice:
        try:
            os.nice(nice)
        except OSError:  # not permitted here: compile at the same priority
            pass


def _compile(scene: CompiledScene, variant=None) -> float:
    """In a compile process: the scene's kernel (or variant) into the disk cache; seconds taken."""
    return warm_up(scene, variant)


def default_processes() -> int:
    """One compile process per core (a compile is single-threaded; more at once on fewer cores
    only delays the first of them), and one more for the service's prewarm, which holds at most
    one."""
    return (os.cpu_count() or 1) + 1


class KernelCompiler:
    def __init__(self, processes: int | None = None, nice: int = 0, own_min_samples: int = 0):
        """own_min_samples: the fewest samples (pixels x spp) of a job that renderable starts the
        scene's own compile for where the universal kernel renders it meanwhile (0: every job)."""
        if processes is not None and processes < 1:
            raise ValueError("processes: must be >= 1")
        self._processes = processes or default_processes()
        self._nice = nice
        self._own_min_samples = own_min_samples
        self._lock = threading.Lock()
        self._pool: ProcessPoolExecutor | None = None  # started on the first compile
        self._compiles: dict[Features, Future] = {}
        self.compiles_started = 0

    def ensure(self, scene: CompiledScene, variant=None) -> Future:
        """A future done once the scene's kernel (or variant: tracer.specialise.UNIVERSAL) is in
        the disk cache (its result: seconds the compile took, 0.0 when nothing was compiled).
        Failed compiles are tried again."""
        # Scenes that share a variant share its compile.
        features = kernel_features(scene.features if variant is None else variant)
        with self._lock:
            known = self._compiles.get(features)
            if known is not None and not (known.done() and known.exception() is not None):
                return known
            if kernel_ready(features):
                future: Future = Future()
                future.set_result(0.0)
            else:
                future = self._submit(scene, variant)
            self._compiles[features] = future
            return future

    def renderable(self, scene: CompiledScene, samples: int | None = None) -> float:
        """Return once some variant can render the scene (samples: the job's pixels x spp, None:
        unknown); seconds waited for a compile. The variant is the one
        tracer.specialise.rendering_variant then picks (they all give the same bits):
        - the scene's own, on disk: at once;
        - the universal one, on disk: at once; the scene's own compile starts meanwhile for a job
          of at least own_min_samples (or of unknown size), and the job moves to it once it is
          on disk;
        - with specialise.universal_first(): the universal one, once it is compiled (or its own,
          where a process is compiling that already);
        - else its own, once it is compiled."""
        variant = rendering_variant(scene.features)
        waited = self.ensure(scene, variant).result()  # at once where it is on disk
        if variant == UNIVERSAL and not universal_first() and (
                samples is None or samples >= self._own_min_samples):
            self.ensure(scene)  # the scene's own, in the background
        return waited

    def busy(self) -> bool:
        """Is any compile running or waiting?"""
        with self._lock:
            return any(not f.done() for f in self._compiles.values())

    def compile(self, scene: CompiledScene, variant=None) -> float:
        """Wait until the scene's kernel (or variant) is in the disk cache; seconds the compile
        took."""
        return self.ensure(scene, variant).result()

    def _submit(self, scene: CompiledScene, variant=None) -> Future:
        for attempt in range(2):
            if self._pool is None:
                self._pool = ProcessPoolExecutor(self._processes, mp_context=lifeline.context(),
                                                 initializer=_lower_priority, initargs=(self._nice,))
            try:
                future = self._pool.submit(_compile, scene, variant)
                self.compiles_started += 1
                return future
            except BrokenProcessPool:  # a compile process died: start a fresh pool once
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None
        raise RuntimeError("the kernel compile pool cannot start processes")

    def shutdown(self) -> None:
        """Stop now: queued compiles are cancelled, running ones abandoned (their processes
        killed), and a job waiting on one gets BrokenProcessPool."""
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            processes = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            lifeline.stop_processes(processes, 0.0)
