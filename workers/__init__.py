"""Runs tile tasks: on local worker processes (the embedded default) or on a Dask cluster.
Imports tracer's public API only.

The names below load on first use (PEP 562): a spawned child imports workers.lifeline first,
and that must not wait for numba (workers.local imports the tracer)."""
from __future__ import annotations

__all__ = ["LocalPool", "WorkerCrashed", "TileTask", "run_tile_task"]

_WHERE = {"LocalPool": ".local", "WorkerCrashed": ".local", "TileTask": ".task",
          "run_tile_task": ".task"}


def __getattr__(name: str):
    if name in _WHERE:
        import importlib
        return getattr(importlib.import_module(_WHERE[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
