"""The service's prewarm: every built-in scene's kernel, the room's first, and the universal
kernel, one compile at a time
while no job's compile waits, and it stops when the service does. (The test servers run without
it: tests/service/conftest.py.)"""
import threading
import time

from service.config import Settings
from service.jobs.manager import DEFAULT_SCENE, JobManager, builtin_scenes
from service.jobs.store import Store


class RecordingCompiler:
    """Stands in for workers.compiler.KernelCompiler: records the feature sets asked for; busy
    (a job's compile waiting) for the first busy_for seconds after the first compile."""

    def __init__(self, busy_for: float = 0.0):
        self.asked, self.busy_seen = [], 0
        self._busy_until = None
        self._busy_for = busy_for

    def compile(self, scene, variant=None) -> float:
        self.asked.append(scene.features if variant is None else variant)
        if self._busy_until is None:
            self._busy_until = time.monotonic() + self._busy_for
        return 0.0

    def busy(self) -> bool:
        busy = self._busy_until is not None and time.monotonic() < self._busy_until
        self.busy_seen += busy
        return busy

    def shutdown(self) -> None:
        pass


def _manager(tmp_path):
    settings = Settings(data_dir=tmp_path, workers=1, prewarm=False, max_running_jobs=0)
    store = Store(tmp_path)
    return JobManager(settings, None, store), store


def test_prewarm_compiles_every_builtin_scene_the_room_first_and_waits_for_jobs_compiles(tmp_path):
    """The room's kernel, then the universal one, then the other built-in scenes'."""
    from service.jobs.manager import load_scene
    from tracer import compile_scene
    from tracer.specialise import UNIVERSAL
    jobs, store = _manager(tmp_path)
    fake = RecordingCompiler(busy_for=1.2)  # > the prewarm's 0.5 s poll: it waits at least twice
    jobs.compiler = fake
    try:
        jobs._prewarm()
    finally:
        jobs.shutdown()
        store.close()
    names = sorted(builtin_scenes(), key=lambda n: n != DEFAULT_SCENE)
    assert names[0] == DEFAULT_SCENE and len(names) >= 6
    own = [compile_scene(load_scene(n)).features for n in names]
    assert fake.asked == own[:1] + [UNIVERSAL] + own[1:]
    assert fake.busy_seen >= 2


def test_prewarm_stops_with_the_service(tmp_path):
    jobs, store = _manager(tmp_path)
    fake = RecordingCompiler(busy_for=60.0)  # a job's compile that never ends
    jobs.compiler = fake
    thread = threading.Thread(target=jobs._prewarm)
    thread.start()
    time.sleep(0.3)
    jobs.shutdown()
    thread.join(timeout=5)
    store.close()
    assert not thread.is_alive()
    assert len(fake.asked) == 1  # the room; the rest were left when the service stopped
