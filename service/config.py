"""One Settings class: every service setting, its default, and its PAINTFARM_* variable.

Command-line flags of `paintfarm serve` override the environment."""
from __future__ import annotations

import os
from pathlib import Path

from pydantic import BaseModel, Field


def _cpu_count() -> int:
    return os.cpu_count() or 1


class Settings(BaseModel):
    host: str = "127.0.0.1"
    port: int = 8000
    #: Local worker processes (ignored with a Dask scheduler). Default: one per core.
    workers: int = Field(default_factory=_cpu_count, ge=1)
    #: SQLite database and job files live here.
    data_dir: Path = Path("paintfarm-data")
    #: tcp://HOST:PORT of a Dask scheduler; None runs the embedded local pool.
    scheduler: str | None = None

    # Limits on what a job may ask for (422 beyond them; 413 for the body).
    max_pixels: int = 4096 * 4096
    max_spp: int = 1 << 20
    max_objects: int = 10_000
    max_body_bytes: int = 4 << 20
    max_tile_size: int = 1024

    #: Progressive passes: the first has this many spp (a fast preview), each next one grows by
    #: pass_growth up to pass_max_spp.
    first_pass_spp: int = 1
    pass_growth: float = 2.0
    pass_max_spp: int = 64
    #: Tile edge when a job does not choose one.
    default_tile_size: int = 64
    #: At start-up, compile (or load) the kernels of the built-in scenes in the background: most
    #: course scenes use the same features as the room, so their first preview comes fast.
    prewarm: bool = True
    #: Niceness added to local worker processes: renders run at a lower CPU priority than the
    #: service process, so the API and the pass engine stay responsive while renders saturate
    #: the cores (0 turns it off; see README "Service" for the measured latency).
    worker_nice: int = Field(10, ge=0, le=19)
    #: Jobs rendering at once; more wait in the queue (their tiles share the pool fairly).
    max_running_jobs: int = 8

    @classmethod
    def from_env(cls, **overrides) -> "Settings":
        values = {}
        for name in cls.model_fields:
            env = os.environ.get(f"PAINTFARM_{name.upper()}")
            if env is not None:
                values[name] = env
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**values)
