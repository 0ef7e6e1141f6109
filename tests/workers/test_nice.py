"""Worker processes run at a lower CPU priority than the process that owns the pool."""
import os
import time

import pytest

from workers import LocalPool


def _niceness(pid):
    return os.getpriority(os.PRIO_PROCESS, pid)


def test_workers_run_at_the_requested_lower_priority():
    pool = LocalPool(1, nice=7)
    try:
        pid = pool.pids()[0]
        # The worker lowers its own priority as it starts; give it a moment.
        deadline = time.time() + 30
        while _niceness(pid) == _niceness(0) and time.time() < deadline:
            time.sleep(0.05)
        assert _niceness(pid) == min(19, _niceness(0) + 7)
    finally:
        pool.shutdown()


def test_bad_niceness_is_rejected():
    with pytest.raises(ValueError, match="nice: must be between 0 and 19"):
        LocalPool(1, nice=20)
