"""Child processes that never outlive the process that started them, however it dies.

Every worker and compile process is a `LifelineProcess` (the `context()` below hands them to
multiprocessing and to ProcessPoolExecutor as their `Process` class). In the child, before its
target runs:
- on Linux, prctl(PR_SET_PDEATHSIG, SIGKILL): the kernel kills the child the moment its parent
  goes, even mid-tile or mid-compile (Numba holds the GIL there, so no Python-level watchdog
  could run). The signal fires when the *thread* that forked the child ends, not only the
  process, so every child is started from one thread that lives as long as the process
  (`_Spawner`): a compile process started from a job's thread would otherwise die with the job.
- everywhere, a watchdog thread that exits the child within WATCHDOG_INTERVAL_S of its parent's
  pid changing (reparented to init or a subreaper): the fallback where prctl is missing.
- a check that the parent is still the one that started it (it may have died before prctl ran).

The multiprocessing resource tracker (started by the first spawn) reads a pipe that the parent
and every spawned child hold open; it exits on end-of-file, so once the children die with the
parent it goes too (it ignores SIGTERM and SIGINT by design).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import multiprocessing.context as mpc
import os
import queue
import signal
import sys
import threading
import time

#: How often a child's watchdog looks at its parent's pid (seconds). The bound on how long a
#: child outlives its parent where PR_SET_PDEATHSIG is not available.
WATCHDOG_INTERVAL_S = 0.5
#: How long a stopping pool waits for its processes to exit on their own before it kills them
#: (seconds): short, so a service told to stop exits within its 2 s even mid-tile.
STOP_GRACE_S = 0.5
#: How long a stopping pool waits for an idle worker (no task sent to it) before it kills it:
#: one in its loop reads the stop at once; one still starting (a replacement for a worker the
#: same SIGTERM to the process group killed: numba's imports take seconds) would otherwise hold
#: the stop for all of STOP_GRACE_S, and it has nothing to lose.
IDLE_STOP_GRACE_S = 0.05
#: linux/prctl.h
_PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int) -> None:
    """In a child process: arrange to exit when the process parent_pid is gone."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # no prctl here: the watchdog alone
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            threading.Event().wait(WATCHDOG_INTERVAL_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def stop_processes(processes, grace_s: float) -> None:
    """Wait up to grace_s in all for the processes to exit, then SIGKILL the rest and reap them."""
    deadline = time.monotonic() + grace_s
    for p in processes:
        try:
            p.join(timeout=max(0.0, deadline - time.monotonic()))
        except (AssertionError, ValueError):  # never started, or closed
            continue
    for p in processes:
        try:
            if p.is_alive():
                p.kill()
                p.join(timeout=1.0)
        except (AssertionError, ValueError, OSError):
            pass


class _Arm:
    """Pickled first in a LifelineProcess: unpickling it in the child calls die_with_parent
    before the rest (the target's module: numba, seconds of imports on a loaded machine) is
    even imported, so a parent killed during those seconds takes the child with it too."""

    def __init__(self, parent_pid: int):
        self.parent_pid = parent_pid

    def __reduce__(self):
        return die_with_parent, (self.parent_pid,)


def _rebuild(_armed, cls, state: dict):
    process = cls.__new__(cls)
    process.__dict__.update(state)
    return process


class LifelineProcess(mpc.SpawnProcess):
    """A spawned process that dies with its parent (see the module's docstring)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._lifeline_parent = os.getpid()

    def start(self) -> None:
        _spawner().call(super().start)

    def __reduce__(self):
        return _rebuild, (_Arm(self._lifeline_parent), type(self), self.__dict__)


class LifelineContext(mpc.SpawnContext):
    """The spawn context with LifelineProcess: for LocalPool and ProcessPoolExecutor alike."""
    Process = LifelineProcess


_CONTEXT = LifelineContext()


def context() -> LifelineContext:
    return _CONTEXT


class _Spawner:
    """One thread, living as long as the process, that starts every child (see above)."""

    def __init__(self):
        self._calls: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._serve, name="process-spawner", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while True:
            fn, done, box = self._calls.get()
            try:
                box.append((True, fn()))
            except BaseException as err:  # handed back to the caller
                box.append((False, err))
            done.set()

    def call(self, fn):
        if threading.current_thread() is self._thread:
            return fn()
        done, box = threading.Event(), []
        self._calls.put((fn, done, box))
        done.wait()
        ok, value = box[0]
        if not ok:
            raise value
        return value


_SPAWNER: _Spawner | None = None
_SPAWNER_LOCK = threading.Lock()


def _spawner() -> _Spawner:
    global _SPAWNER
    with _SPAWNER_LOCK:
        if _SPAWNER is None or os.getpid() != _SPAWNER_PID[0]:
            _SPAWNER = _Spawner()
            _SPAWNER_PID[0] = os.getpid()
        return _SPAWNER


_SPAWNER_PID = [0]
