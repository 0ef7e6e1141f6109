"""The serving process's interpreter settings, applied once by `paintfarm serve`.

- GIL switch interval (GIL_SWITCH_INTERVAL_S): the event loop, the request threads, the pass
  engines and the worker pool's supervisor share one GIL; a thread that wakes waits at most
  this long for one that computes.
- Pauses of the cyclic garbage collector. A full (generation 2) collection walks every tracked
  object while holding the GIL, and the service holds one job per POST. Two things keep those
  pauses short. A queued job is few objects (about 13: its scene is one string,
  service.jobs.records.SceneText, and its model is made when it starts); as dicts, lists,
  models and threading objects it was about 130, and the full collections of a burst of
  POSTs at 200/s then paused every request for 35-60 ms every ~2.5 s, the tail of POST /jobs.
  And after each full collection the survivors are frozen (gc.freeze: moved to a generation
  the collector does not walk), so the next one walks only what is newer. Frozen objects are
  still freed by reference counting, which is how records, scenes and jobs go; only a
  reference cycle formed among them later would wait, so every GC_UNFREEZE_S the freeze is
  lifted and the next full collection walks everything once.
"""
from __future__ import annotations

import atexit
import gc
import sys
import time

from service.config import GC_UNFREEZE_S, GIL_SWITCH_INTERVAL_S

_last_unfreeze = [0.0]


def _after_collection(phase: str, info: dict) -> None:
    if phase != "stop" or info.get("generation") != 2:
        return
    now = time.monotonic()
    if now - _last_unfreeze[0] >= GC_UNFREEZE_S:
        _last_unfreeze[0] = now
        gc.unfreeze()  # the next full collection walks everything once
    else:
        gc.freeze()


def _uninstall() -> None:
    if _after_collection in gc.callbacks:
        gc.callbacks.remove(_after_collection)
    gc.unfreeze()


def install() -> None:
    """Apply both to this process (once; `paintfarm serve` calls it before the app starts)."""
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    if _after_collection not in gc.callbacks:
        _last_unfreeze[0] = time.monotonic()
        gc.freeze()  # what start-up made (modules, the app) is never garbage
        gc.callbacks.append(_after_collection)
        # At exit, let the interpreter's last collections see everything again (extension
        # modules such as OpenImageIO's check at shutdown that their objects were freed).
        atexit.register(_uninstall)
