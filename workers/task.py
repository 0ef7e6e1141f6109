"""The unit of work every backend runs: one rectangle x one sample range of one scene."""
from __future__ import annotations

import dataclasses
import os
import signal
from collections import OrderedDict
from dataclasses import dataclass

from tracer import CompiledScene, Rect, TileResult, TileState, render_tile

#: Fault injection for the fault tests: "WxH@X0,Y0" makes the process running the tile at
#: (X0, Y0) of any W x H image kill itself with SIGKILL, as a crashing kernel would. Unset in
#: normal use.
FAULT_ENV = "PAINTFARM_FAULT_KILL_TILE"


#: Compiled scenes a worker process keeps, by key; the least recently used goes first.
SCENE_CACHE_SIZE = 4


@dataclass(frozen=True)
class SceneRef:
    """Stands in for a CompiledScene the worker already holds (CompiledScene.key)."""
    key: str


class SceneCache:
    """A worker's scenes by key: a big scene is sent to each worker once, not with every tile."""

    def __init__(self, size: int = SCENE_CACHE_SIZE):
        self.size = size
        self._scenes: OrderedDict[str, CompiledScene] = OrderedDict()

    def put(self, scene: CompiledScene) -> None:
        self._scenes[scene.key] = scene
        self._scenes.move_to_end(scene.key)
        while len(self._scenes) > self.size:
            self._scenes.popitem(last=False)

    def resolve(self, task: "TileTask") -> "TileTask | None":
        """The task with its scene: kept from a full task, or looked up for a SceneRef (None
        when this worker does not hold it)."""
        if isinstance(task.scene, SceneRef):
            scene = self._scenes.get(task.scene.key)
            if scene is None:
                return None
            self._scenes.move_to_end(scene.key)
            return dataclasses.replace(task, scene=scene)
        if task.scene.key:
            self.put(task.scene)
        return task


@dataclass(frozen=True)
class TileTask:
    scene: CompiledScene
    rect: Rect
    sample_start: int
    sample_count: int
    start: TileState | None = None
    job_id: str = ""
    #: Adaptive passes: (x0, y0, w, h, start, count) of each block of rect, which replace
    #: sample_start and sample_count (then the mean count, for the fair share's work).
    blocks: tuple[tuple[int, int, int, int, int, int], ...] | None = None
    #: The fair share's measure of the task's work: estimated CPU microseconds (pixels x samples
    #: x the scene's probed cost of a sample, workers.split); None counts pixels x samples.
    cost: float | None = None

    @property
    def work(self) -> float:
        r = self.rect
        return self.cost if self.cost is not None else r.w * r.h * self.sample_count

    def by_reference(self) -> "TileTask":
        """This task with its scene replaced by a SceneRef: a few hundred bytes to send."""
        return dataclasses.replace(self, scene=SceneRef(self.scene.key))

    def describe(self) -> str:
        r = self.rect
        if self.blocks:
            return (f"tile at ({r.x0}, {r.y0}) size {r.w}x{r.h}, {len(self.blocks)} blocks, samples "
                    f"from [{min(b[4] for b in self.blocks)}, "
                    f"{max(b[4] + b[5] for b in self.blocks)})")
        return (f"tile at ({r.x0}, {r.y0}) size {r.w}x{r.h}, samples "
                f"[{self.sample_start}, {self.sample_start + self.sample_count})")


def run_tile_task(task: TileTask) -> TileResult:
    fault = os.environ.get(FAULT_ENV)
    if fault and fault == f"{task.scene.width}x{task.scene.height}@{task.rect.x0},{task.rect.y0}":
        os.kill(os.getpid(), signal.SIGKILL)
    r = task.rect
    return render_tile(task.scene, r.x0, r.y0, r.w, r.h, task.sample_start, task.sample_count,
                       task.start, task.blocks)
