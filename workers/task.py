"""The unit of work every backend runs: one rectangle x one sample range of one scene."""
from __future__ import annotations

import os
import signal
from dataclasses import dataclass

from tracer import CompiledScene, Rect, TileResult, TileState, render_tile

#: Fault injection for the fault tests: "WxH@X0,Y0" makes the process running the tile at
#: (X0, Y0) of any W x H image kill itself with SIGKILL, as a crashing kernel would. Unset in
#: normal use.
FAULT_ENV = "PAINTFARM_FAULT_KILL_TILE"


@dataclass(frozen=True)
class TileTask:
    scene: CompiledScene
    rect: Rect
    sample_start: int
    sample_count: int
    start: TileState | None = None
    job_id: str = ""

    def describe(self) -> str:
        r = self.rect
        return (f"tile at ({r.x0}, {r.y0}) size {r.w}x{r.h}, samples "
                f"[{self.sample_start}, {self.sample_start + self.sample_count})")


def run_tile_task(task: TileTask) -> TileResult:
    fault = os.environ.get(FAULT_ENV)
    if fault and fault == f"{task.scene.width}x{task.scene.height}@{task.rect.x0},{task.rect.y0}":
        os.kill(os.getpid(), signal.SIGKILL)
    r = task.rect
    return render_tile(task.scene, r.x0, r.y0, r.w, r.h, task.sample_start, task.sample_count,
                       task.start)
