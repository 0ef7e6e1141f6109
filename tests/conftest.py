"""Session-wide: the test suite ends with no process of its own left behind.

Every process the session starts (servers, their worker and compile processes, pools the tests
make in this process, `paintfarm render` and `paintfarm batch` runs) inherits the environment
variable LEFTOVER_MARKER with a value unique to this session. At the end the session looks for
live processes whose environment carries it (Linux: /proc/PID/environ), gives them
LEFTOVER_GRACE_S to go, and fails the run naming those that stayed (then kills them, so one
failing run does not leave them for the next)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

LEFTOVER_MARKER = "PAINTFARM_TEST_SESSION"
#: Seconds the session's processes get to exit after the last test (a worker that noticed its
#: parent go exits within workers.lifeline.WATCHDOG_INTERVAL_S; a server stopping, within 2 s).
LEFTOVER_GRACE_S = 5.0

_TOKEN = f"{os.getpid()}-{uuid.uuid4().hex[:12]}"
os.environ[LEFTOVER_MARKER] = _TOKEN

# The servers and commands the tests start run their workers and compiles at the test processes'
# priority, not the service's default nice 10: on two cores, a niced compile shares a core with
# two busy processes of nice 0 (schemathesis and its server, say) at about a tenth of a core, so
# a browser test waiting on a 25 s compile could wait past its 120 s timeout. The niceness itself
# is tested in tests/workers/test_nice.py.
os.environ.setdefault("PAINTFARM_WORKER_NICE", "0")

# Every scene renders on the universal kernel unless a test asks for a scene's own variant: one
# compile of about two minutes, started with the session (tests/prewarm.py), instead of one of
# 20-85 s per feature set the tests use (the bits are the same: tests/tracer/
# test_universal_kernel.py). The tests of the own variants name them; the slow run compares
# every feature set's own variant with the stored images.
os.environ.setdefault("PAINTFARM_UNIVERSAL_FIRST", "1")
#: "0" leaves the session's kernels to the first test that needs them (no background compile).
PREWARM_ENV = "PAINTFARM_TEST_PREWARM"
_prewarm: "subprocess.Popen | None" = None


def session_processes(token: str = _TOKEN) -> list[tuple[int, str]]:
    """(pid, command line) of the live processes started by this session, itself left out."""
    needle = f"{LEFTOVER_MARKER}={token}".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if needle not in (entry / "environ").read_bytes().split(b"\0"):
                continue
            stat = (entry / "stat").read_text()
            if stat[stat.rindex(")") + 2] in "ZX":  # a zombie holds nothing; its parent reaps it
                continue
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:  # gone meanwhile, or not ours to read
            continue
        ppid = int(stat[stat.rindex(")") + 2:].split()[1])
        if ppid == os.getpid() and ("multiprocessing.resource_tracker" in cmd
                                    or "multiprocessing.forkserver" in cmd):
            # The tracker and the fork server of pools this process ran: each reads a pipe this
            # process holds, so it ends at end-of-file when the session's process exits
            # (workers.lifeline).
            continue
        found.append((int(entry.name), cmd.strip()))
    return found


def pytest_sessionstart(session):
    """In the controlling process: compile the session's kernels in the background."""
    global _prewarm
    if hasattr(session.config, "workerinput") or os.environ.get(PREWARM_ENV) == "0" or \
            session.config.option.collectonly:
        return
    root = Path(__file__).resolve().parents[1]
    _prewarm = subprocess.Popen([sys.executable, "-m", "tests.prewarm"], cwd=root,
                                start_new_session=True)


#: Test files that go first. pytest-xdist hands each test process whole files (--dist loadfile),
#: the files with the most tests first; the schemathesis runs are the longest file (a minute of
#: work, three tests), so after the others they were the run's last minute on one process while
#: the other had finished. First, they also need no kernel (their jobs stay queued) while the
#: universal kernel compiles.
FIRST_FILES = ("tests/service/test_schemathesis.py",)


def pytest_collection_modifyitems(session, config, items):
    """The order in which pytest-xdist hands out the files (--no-loadscope-reorder in
    pyproject.toml: this order, not its own): FIRST_FILES, then the files with the most tests
    first, as its own order would have them."""
    count: dict[str, int] = {}
    for item in items:
        path = item.nodeid.split("::")[0]
        count[path] = count.get(path, 0) + 1

    def rank(item):
        path = item.nodeid.split("::")[0]
        first = FIRST_FILES.index(path) if path in FIRST_FILES else len(FIRST_FILES)
        return first, -count[path]
    items.sort(key=rank)  # stable: a file's tests keep their order


def _stop_prewarm() -> None:
    """A session shorter than the compiles (one test file, say) stops them: the kernel half
    compiled leaves nothing in the disk cache."""
    if _prewarm is not None and _prewarm.poll() is None:
        try:
            os.killpg(_prewarm.pid, signal.SIGKILL)
        except OSError:
            pass
        _prewarm.wait()


def pytest_sessionfinish(session, exitstatus):
    if not hasattr(session.config, "workerinput"):
        _stop_prewarm()
    if not sys.platform.startswith("linux"):
        return
    if hasattr(session.config, "workerinput"):
        # A pytest-xdist worker: its siblings carry the same marker and may still run. The
        # controlling process checks once every worker has gone.
        return
    deadline = time.monotonic() + LEFTOVER_GRACE_S
    left = session_processes()
    while left and time.monotonic() < deadline:
        time.sleep(0.2)
        left = session_processes()
    if not left:
        return
    lines = "\n".join(f"  pid {pid}: {cmd[:200]}" for pid, cmd in left)
    print(f"\ntests/conftest.py: {len(left)} process(es) started by this test session are still "
          f"running {LEFTOVER_GRACE_S:g} s after it ended (killed now):\n{lines}", file=sys.stderr)
    for pid, _ in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    session.exitstatus = pytest.ExitCode.TESTS_FAILED
