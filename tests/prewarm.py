"""The test session's two kernels, compiled at its start in the background (tests/conftest.py
starts `python -m tests.prewarm`), two processes at once: the universal kernel, on which every
test's scene renders unless a test asks for its own variant (PAINTFARM_UNIVERSAL_FIRST, which
the session sets), and the room's own variant, which the tests of own variants, `paintfarm
bench` and `paintfarm convergence` load. A kernel already on disk is not compiled again; a test
that needs a kernel while it compiles waits for it (tracer.specialise.first_run) instead of
compiling it a second time."""
from tracer import DEFAULT_SCENE, compile_scene, load_scene
from tracer.specialise import UNIVERSAL
from workers.compiler import KernelCompiler


def main() -> None:
    room = compile_scene(load_scene(DEFAULT_SCENE))
    compiler = KernelCompiler(processes=2)
    try:
        for future in [compiler.ensure(room, UNIVERSAL), compiler.ensure(room)]:
            future.result()
    finally:
        compiler.shutdown()


if __name__ == "__main__":
    main()
