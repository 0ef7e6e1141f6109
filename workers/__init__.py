"""Runs tile tasks: on local worker processes (the embedded default) or on a Dask cluster.
Imports tracer's public API only."""
from .local import LocalPool, WorkerCrashed
from .task import TileTask, run_tile_task

__all__ = ["LocalPool", "WorkerCrashed", "TileTask", "run_tile_task"]
