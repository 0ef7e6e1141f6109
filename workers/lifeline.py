"""Child processes that never outlive the process that started them, however it dies, and that
start in milliseconds.

Every worker and compile process is a `LifelineProcess` (the `context()` below hands them to
multiprocessing and to ProcessPoolExecutor as their `Process` class).

Where the platform has it (Linux, macOS), a child is forked by multiprocessing's fork server: a
process started once by the first child, that has imported what every child needs (numpy,
Numba, the tracer and these workers) and set up Numba's compiler (FORKSERVER_PRELOAD). A
spawned child did all of that itself, about 1 s of CPU before its first tile (0.06 s forked):
a service with 16 workers spent 16 s of CPU starting them, every replacement for a crashed
worker waited that long, and the test suite's ~200 worker processes spent over 3 minutes of
CPU on it. The commands that have imported all of that already (`paintfarm serve`,
`batch`, `render`) fork the fork server from themselves at start (fork_server_from_here), so
it imports nothing again either: a test server's fork server cost 0.5 s of CPU instead of 1.1. Forking the fork server is safe where forking the service would not be: it runs one
Python thread and holds no lock across threads (numpy's BLAS pool re-creates itself in a forked
child), where the service runs uvicorn, the pass engines and the pool's supervisor. Where there
is no fork server (Windows), children are spawned.

What a forked child would otherwise inherit from the fork server rather than from its parent:
- the environment: each child takes its parent's os.environ as it was when the child was made
  (the fork server's is that of whichever moment it started);
- its parent: the fork server. The chain that kills a child with the process that asked for it:
  the fork server exits when that process is gone (it reads end-of-file on a pipe that only
  that process holds: each child closes its copy first thing), and each child dies with the
  fork server, as below.

In the child, before its target runs (and before its module is even unpickled):
- on Linux, prctl(PR_SET_PDEATHSIG, SIGKILL): the kernel kills the child the moment its parent
  (the fork server, or the spawning process) goes, even mid-tile or mid-compile (Numba holds
  the GIL there, so no Python-level watchdog could run);
- everywhere, a watchdog thread that exits the child within WATCHDOG_INTERVAL_S of its parent's
  pid changing (reparented to init or a subreaper): the fallback where prctl is missing;
- a check that the parent is still the one that started it (it may have died before prctl ran);
- SIGINT ignored: Ctrl-C in a terminal reaches every process of the group, and stopping the
  children is their parent's part (workers.local also waits RESPAWN_AFTER_STOP_SIGNAL_S before it
  replaces a worker a SIGTERM to the group stopped).

The multiprocessing resource tracker (started with the first child) reads a pipe that the
parent and every child hold open; it exits on end-of-file, so once the children die with the
parent it goes too (it ignores SIGTERM and SIGINT by design).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import multiprocessing
import multiprocessing.context as mpc
import multiprocessing.forkserver as forkserver
import os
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
#: one in its loop reads the stop at once; one still starting (a replacement for a crashed
#: worker: a spawned one imports Numba for seconds, a forked one still loads its kernel) would
#: otherwise hold the stop for all of STOP_GRACE_S, and it has nothing to lose.
IDLE_STOP_GRACE_S = 0.05
#: The exit code multiprocessing gives a forked child once the fork server that reports it is gone
#: (multiprocessing/popen_forkserver.py): the child died with the fork server.
FORKSERVER_GONE_EXITCODE = 255
#: linux/prctl.h
_PR_SET_PDEATHSIG = 1
#: What the fork server imports once, so that no child does it again: the tracer (numpy,
#: Numba, the kernels' Python side), the two kinds of child's own modules, and Numba's
#: compiler set up (workers/forkserver_preload.py).
FORKSERVER_PRELOAD = ["workers.forkserver_preload"]
#: Fork children from a fork server where the platform has one; spawn them elsewhere.
USE_FORKSERVER = "forkserver" in multiprocessing.get_all_start_methods()
#: Environment variables the preloaded modules read when imported, not when called: the
#: kernel cache's folder (tracer.kernels.jit points Numba's cache there) and Numba's settings.
#: A child made after one of them changed gets a fork server started afresh.
IMPORT_TIME_ENV_PREFIXES = ("PAINTFARM_CACHE_DIR", "NUMBA_")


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
    (and takes the parent's environment) before the rest (the target's module: Numba, seconds
    of imports for a spawned child on a loaded machine) is even unpickled, so a parent killed
    during those seconds takes the child with it too."""

    def __init__(self, parent_pid: int, environ: dict[str, str]):
        self.parent_pid = parent_pid
        self.environ = environ

    def __reduce__(self):
        return _arm, (self.parent_pid, self.environ)


def _arm(parent_pid: int, environ: dict[str, str]) -> None:
    # Ctrl-C reaches the whole foreground process group: the parent stops its children in
    # order (or they die with it), as for the fork server, which ignores SIGINT too. Raised
    # here, KeyboardInterrupt would end a worker mid-tile and its pool replace it as a crash.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if os.environ != environ:
        os.environ.clear()
        os.environ.update(environ)
    if USE_FORKSERVER:
        # The fork server hands every child the write end of the pipe it watches, and it exits
        # only once every holder is gone, so a child holding it would keep the fork server, and
        # so itself, alive after the parent died. The children start no processes of their own.
        alive = forkserver._forkserver._forkserver_alive_fd
        if alive is not None:
            os.close(alive)
            forkserver._forkserver._forkserver_alive_fd = None
    die_with_parent(parent_pid)


def _rebuild(_armed, cls, state: dict):
    process = cls.__new__(cls)
    process.__dict__.update(state)
    return process


_BaseProcess = mpc.ForkServerProcess if USE_FORKSERVER else mpc.SpawnProcess
_BaseContext = mpc.ForkServerContext if USE_FORKSERVER else mpc.SpawnContext


def _import_time_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k.startswith(IMPORT_TIME_ENV_PREFIXES)}


_SERVER_ENV: list[dict | None] = [None]
_SERVER_LOCK = threading.Lock()


def _forkserver_pid() -> int:
    """The running fork server's pid (started if it is not): the parent of every child.

    One whose preloaded modules saw other values of IMPORT_TIME_ENV_PREFIXES than this
    process has now is stopped first (its children with it: a service never changes them; a
    test that points the kernel cache elsewhere does). ForkServer's _stop and _forkserver_pid
    are not public, but they are there since the fork server exists (Python 3.4)."""
    server = forkserver._forkserver
    env = _import_time_env()
    with _SERVER_LOCK:
        if _SERVER_ENV[0] is not None and _SERVER_ENV[0] != env:
            server._stop()
        server.ensure_running()
        _SERVER_ENV[0] = env
        return server._forkserver_pid


def fork_server_from_here() -> bool:
    """Make this process's fork server a fork of this process, now; True if it did.

    multiprocessing starts its fork server as a fresh interpreter, which imports numpy, Numba
    and the tracer again (~0.7 s of CPU) before it can fork a first child. A command that has
    imported them already (`paintfarm serve`, `batch`, `render`) forks it from itself instead,
    and the fork server only sets up Numba's compiler (the preload's last step) before it
    serves. Forking is safe only while this process runs one thread and has not loaded Embree
    (its device's TBB threads would not be in the fork), so call it early: where either is not
    so, nothing happens and the fork server is spawned when the first child is asked for.

    The fork server and its children hold the files this process had open at the fork (a
    spawned one holds none): call it before opening any that matter (a database, a lock). It
    never runs this process's exit code or finalisers (it leaves with os._exit), so nothing
    inherited is flushed or closed twice. No lock is taken: with one thread there is no race,
    and a lock held across the fork would stay held in every child."""
    from tracer import embree

    if not USE_FORKSERVER or threading.active_count() > 1 or embree.loaded():
        return False
    from multiprocessing import connection, resource_tracker, util
    import socket

    server = forkserver._forkserver
    if server._forkserver_pid is not None:
        return False
    resource_tracker.ensure_running()  # as ensure_running does first: the children share it
    with socket.socket(socket.AF_UNIX) as listener:  # what ForkServer.ensure_running sets up
        address = connection.arbitrary_address("AF_UNIX")
        listener.bind(address)
        if not util.is_abstract_socket_namespace(address):
            os.chmod(address, 0o600)
        listener.listen()
        alive_r, alive_w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the fork server
            try:
                os.close(alive_w)
                forkserver.main(listener.fileno(), alive_r, FORKSERVER_PRELOAD)
            finally:
                os._exit(0)
        os.close(alive_r)
    server._forkserver_address = address
    server._forkserver_alive_fd = alive_w
    server._forkserver_pid = pid
    _SERVER_ENV[0] = _import_time_env()
    return True


class LifelineProcess(_BaseProcess):
    """A child process that dies with its parent (see the module's docstring)."""

    def start(self) -> None:
        self._lifeline = _Arm(_forkserver_pid() if USE_FORKSERVER else os.getpid(),
                              dict(os.environ))
        super().start()

    def __reduce__(self):
        state = {k: v for k, v in self.__dict__.items() if k != "_lifeline"}
        return _rebuild, (self._lifeline, type(self), state)


class LifelineContext(_BaseContext):
    """The fork-server (or spawn) context with LifelineProcess: for LocalPool and
    ProcessPoolExecutor alike."""
    Process = LifelineProcess


_CONTEXT = LifelineContext()
if USE_FORKSERVER:
    _CONTEXT.set_forkserver_preload(FORKSERVER_PRELOAD)


def context() -> LifelineContext:
    return _CONTEXT
