"""The local pool's supervision of its workers when they are stopped by a signal rather than
crashing: the tile in flight runs again on a live worker without counting an attempt, and the
stopped worker is replaced only after workers.local.RESPAWN_AFTER_STOP_SIGNAL_S (a stop signal
to the whole process group stops the service too; a replacement then would be wasted)."""
import os
import signal
import time

import numpy as np

from tests.workers.test_scene_shipping import small
from tracer import Rect, render_tile
from workers import LocalPool, TileTask
from workers.local import RESPAWN_AFTER_STOP_SIGNAL_S

RECT = Rect(0, 0, 8, 8)
#: Samples a pixel of the long tile: about a second on one core, long enough to be stopped.
LONG_SPP = 20000


def _wait(condition, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def test_a_worker_stopped_mid_tile_is_replaced_late_and_its_tile_runs_again():
    scene = small(1)
    pool = LocalPool(2)
    try:
        pool.submit(TileTask(scene, RECT, 0, 2)).result(timeout=120)  # the kernel loaded
        long = pool.submit(TileTask(scene, RECT, 0, LONG_SPP))
        _wait(lambda: any(w.job is not None for w in pool._workers), 10)
        busy = next(i for i, w in enumerate(pool._workers) if w.job is not None)
        victim = pool.pids()[busy]
        os.kill(victim, signal.SIGTERM)
        stopped_at = time.monotonic()
        got = long.result(timeout=120)  # on the other worker
        want = render_tile(scene, 0, 0, 8, 8, 0, LONG_SPP)
        assert np.array_equal(got.state.sum_a, want.state.sum_a)
        assert pool.crashes == 0  # a stop is not the tile's fault
        if time.monotonic() - stopped_at < RESPAWN_AFTER_STOP_SIGNAL_S * 0.8:
            assert pool.pids()[busy] == victim  # not replaced yet
        _wait(lambda: pool.pids()[busy] != victim, RESPAWN_AFTER_STOP_SIGNAL_S + 10)
        again = [pool.submit(TileTask(scene, RECT, 0, 2)) for _ in range(4)]
        assert all(f.result(timeout=60) is not None for f in again)
        assert pool.crashes == 0 and all(w.process.is_alive() for w in pool._workers)
    finally:
        pool.shutdown()


def test_a_worker_killed_is_replaced_at_once_and_counted():
    pool = LocalPool(1)
    try:
        pool.submit(TileTask(small(1), RECT, 0, 2)).result(timeout=120)
        victim = pool.pids()[0]
        os.kill(victim, signal.SIGKILL)
        _wait(lambda: pool.pids()[0] != victim, RESPAWN_AFTER_STOP_SIGNAL_S * 0.5)
        assert pool.crashes == 1
        assert pool.submit(TileTask(small(1), RECT, 0, 2)).result(timeout=60) is not None
    finally:
        pool.shutdown()
