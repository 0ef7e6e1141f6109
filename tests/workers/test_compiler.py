"""Kernel compiles in their own processes (workers.compiler): the kernel a compile process
leaves in the disk cache is the one another process loads, and a feature set compiles once."""
import json
import subprocess
import sys
from pathlib import Path

from tracer import compile_scene, parse_scene
from tracer.specialise import kernel_ready
from workers.compiler import KernelCompiler

ROOT = Path(__file__).resolve().parents[2]
SCENES = json.loads((ROOT / "tests" / "data" / "feature_scenes.json").read_text())

#: Run in a fresh process: render a tile of the planes-only scene; print Numba's cache counters.
LOAD = """
import json, sys
from tracer import compile_scene, parse_scene, render_tile
from tracer.specialise import tile_kernel
scene = compile_scene(parse_scene(json.loads(sys.argv[1])))
r = render_tile(scene, 0, 0, 8, 8, 0, 2)
stats = tile_kernel(scene.features).stats
print(json.dumps({"hits": sum(stats.cache_hits.values()), "misses": sum(stats.cache_misses.values()),
                  "sum": float(r.state.sum_a.sum() + r.state.sum_b.sum())}))
"""


def _load_elsewhere(scene: dict, env: dict) -> dict:
    out = subprocess.run([sys.executable, "-c", LOAD, json.dumps(scene)], cwd=ROOT, env=env,
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_a_compile_process_leaves_a_kernel_another_process_loads(tmp_path, monkeypatch):
    import os
    monkeypatch.setenv("PAINTFARM_CACHE_DIR", str(tmp_path / "kernels"))  # nothing compiled
    scene = compile_scene(parse_scene(SCENES["planes_only"]))
    assert not kernel_ready(scene.features)
    compiler = KernelCompiler(processes=2)
    try:
        first, again = compiler.ensure(scene), compiler.ensure(scene)
        assert first is again  # one compile per feature set, however many jobs wait on it
        assert first.result() > 0.0
        assert compiler.compiles_started == 1
    finally:
        compiler.shutdown()
    assert kernel_ready(scene.features)
    loaded = _load_elsewhere(SCENES["planes_only"], dict(os.environ))
    assert loaded["misses"] == 0 and loaded["hits"] >= 1, loaded
    assert loaded["sum"] > 0.0
    # A new compiler (a restarted service) finds the kernel on disk: no compile process at all.
    fresh = KernelCompiler()
    assert fresh.compile(scene) == 0.0 and fresh.compiles_started == 0
    fresh.shutdown()


def test_with_the_universal_kernel_on_disk_a_job_does_not_wait_for_its_own_compile(tmp_path,
                                                                                     monkeypatch):
    """renderable returns at once while the scene's own compile runs where the universal kernel
    is on disk (its marker here: nothing renders), and the compile is under way meanwhile."""
    from tracer import specialise
    from tracer.specialise import UNIVERSAL, kernel_features, mark_ready, rendering_variant
    monkeypatch.setenv("PAINTFARM_CACHE_DIR", str(tmp_path / "kernels"))  # nothing compiled
    monkeypatch.setattr(specialise, "_warm", set())  # nor run in this process by other tests
    monkeypatch.delenv(specialise.UNIVERSAL_FIRST_ENV, raising=False)  # a service's default
    scene = compile_scene(parse_scene(SCENES["planes_only"]))
    own = kernel_features(scene.features)
    assert rendering_variant(scene.features) == own  # no universal: its own, compiled on first use
    mark_ready(UNIVERSAL)
    assert rendering_variant(scene.features) == UNIVERSAL
    compiler = KernelCompiler(processes=1)
    try:
        assert compiler.renderable(scene) == 0.0
        assert compiler.compiles_started == 1 and compiler.busy()  # its own, in the background
    finally:
        compiler.shutdown()  # abandoned mid-compile: nothing is left in the cache
    assert not kernel_ready(scene.features)


def test_a_short_job_stays_on_the_universal_kernel_and_a_long_one_compiles_its_own(tmp_path,
                                                                                 monkeypatch):
    """own_min_samples (the service's PAINTFARM_OWN_KERNEL_MIN_SAMPLES): with the universal kernel
    on disk, a job below it starts no compile; one at it starts its own. With
    PAINTFARM_UNIVERSAL_FIRST, no job starts its own."""
    from tracer import specialise
    from tracer.specialise import UNIVERSAL, mark_ready
    monkeypatch.setenv("PAINTFARM_CACHE_DIR", str(tmp_path / "kernels"))  # nothing compiled
    monkeypatch.setattr(specialise, "_warm", set())
    monkeypatch.delenv(specialise.UNIVERSAL_FIRST_ENV, raising=False)
    scene = compile_scene(parse_scene(SCENES["planes_only"]))
    mark_ready(UNIVERSAL)  # its marker only: nothing here renders
    compiler = KernelCompiler(processes=1, own_min_samples=1000)
    try:
        assert compiler.renderable(scene, 999) == 0.0 and compiler.compiles_started == 0
        monkeypatch.setenv(specialise.UNIVERSAL_FIRST_ENV, "1")
        assert compiler.renderable(scene, 1000) == 0.0 and compiler.compiles_started == 0
        monkeypatch.delenv(specialise.UNIVERSAL_FIRST_ENV)
        assert compiler.renderable(scene, 1000) == 0.0 and compiler.compiles_started == 1
        assert compiler.renderable(scene, None) == 0.0 and compiler.compiles_started == 1  # shared
    finally:
        compiler.shutdown()
