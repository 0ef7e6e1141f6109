"""The patches of Numba's IR passes are active and compute what Numba's own code does: the
inliner (tracer.kernels.inlining), SSA reconstruction (tracer.kernels.ssa) and the live-variable
analysis (tracer.kernels.liveness)."""
import numpy as np
import pytest
from numba import njit
from numba.core import analysis, compiler
from numba.core import ssa as numba_ssa

from tracer.kernels import inlining, integrator, liveness, ssa


def test_the_patch_is_installed_with_this_numba():
    from numba.core import inline_closurecall
    assert inlining.install()
    assert getattr(inline_closurecall.InlineWorker.inline_ir, "_paintfarm_shared_memo", False)
    assert hasattr(inline_closurecall.InlineWorker.run_untyped_passes, "_paintfarm_kept_ir")


@njit(inline="always")
def _clamped_sum(values, low, high):
    total = 0.0
    for v in values:  # a loop and branches: several blocks, variables shared between them
        if v < low:
            total += low
        elif v > high:
            total += high
        else:
            total += v
    return total


@njit(inline="always")
def _twice(values, low, high):
    return _clamped_sum(values, low, high) + _clamped_sum(values[::-1], low, high)


@njit
def _caller(values):
    a = _twice(values, 0.25, 0.75)
    b = _twice(values, 0.5, 0.5)
    return a, b


def test_nested_inlined_helpers_compute_what_python_does():
    values = np.linspace(0.0, 1.0, 11)
    expected_a = 2 * sum(min(max(v, 0.25), 0.75) for v in values)
    expected_b = 2 * 0.5 * len(values)
    a, b = _caller(values)
    assert abs(a - expected_a) < 1e-12 and b == expected_b


def test_kept_untyped_ir_is_reused_and_bounded(monkeypatch):
    """A helper inlined at several call sites has its untyped IR made once; the kept IR never
    grows past UNTYPED_IR_KEPT (least recently used dropped first)."""
    from numba.core import inline_closurecall
    kept = inline_closurecall.InlineWorker.run_untyped_passes._paintfarm_kept_ir
    bound = len(kept) + 3  # room for this test's helpers, not for every one of them twice
    monkeypatch.setattr(inlining, "UNTYPED_IR_KEPT", bound)

    @njit(inline="always")
    def _double(x):
        return 2.0 * x

    @njit
    def _four_sites(x):
        return _double(x) + _double(x + 1.0) + _double(x + 2.0) + _double(x + 3.0)

    assert _four_sites(1.0) == 2.0 * (1.0 + 2.0 + 3.0 + 4.0)
    assert sum(1 for key in kept if key[0] is _double.py_func) == 1
    assert len(kept) <= bound
    monkeypatch.setattr(inlining, "UNTYPED_IR_KEPT", 1)

    @njit
    def _two_helpers(x):
        return _double(x) + _clamped_sum(np.array([x]), 0.0, 1.0)

    assert _two_helpers(0.5) == 1.5
    assert len(kept) == 1


def _branchy(n_blocks: int = 40):
    """A function of loops and branches that assigns a few variables again and again, some used
    only far below: SSA violators whose phi nodes land in blocks that never mention them."""
    lines = ["def branchy(x, n):", "    a = b = c = d = 0.0"]
    for k in range(n_blocks):
        v, w = "abcd"[k % 4], "abcd"[(k + 1) % 4]
        lines += [f"    if x > {k}:", f"        {v} = {w} + {k}", "    else:",
                  f"        for i in range(n):", f"            {w} = {w} * 0.5 + i"]
    lines.append("    return a + b + c + d")
    scope: dict = {}
    exec("\n".join(lines), scope)
    return scope["branchy"]


FUNCTIONS = {"trace_tile": integrator.trace_tile.py_func,
             "light_sample": integrator.light_sample.py_func,
             "closest_hit_begin": integrator.closest_hit_begin.py_func, "branchy": _branchy()}


def _statements(blocks):
    return [(label, [str(stmt) for stmt in block.body]) for label, block in blocks.items()]


def test_the_ssa_and_liveness_patches_are_installed_with_this_numba():
    assert ssa.install() and liveness.install()
    assert getattr(numba_ssa._run_ssa, "_paintfarm_mentions", False)
    assert getattr(analysis.compute_live_map, "_paintfarm_bitsets", False)


@pytest.mark.parametrize("name", FUNCTIONS)
def test_ssa_reconstruction_gives_numba_s_own_ir(name):
    """The same statements in the same blocks, fresh names and phi nodes included, as Numba's
    own _run_ssa on a second copy of the same IR, and the same left in the input (Numba's
    rewrite shares the argument lists of the calls it copies)."""
    func = FUNCTIONS[name]
    mine, theirs = compiler.run_frontend(func), compiler.run_frontend(func)
    out = numba_ssa._run_ssa(mine.blocks)
    expected = numba_ssa._run_ssa.__wrapped__(theirs.blocks)
    assert _statements(out) == _statements(expected)
    assert _statements(mine.blocks) == _statements(theirs.blocks)
    assert any("phi" in line for _, body in _statements(out) for line in body)


@pytest.mark.parametrize("name", FUNCTIONS)
@pytest.mark.parametrize("in_ssa", [False, True], ids=["ir", "ssa"])
def test_live_map_on_bitsets_is_numba_s_own(name, in_ssa):
    func_ir = compiler.run_frontend(FUNCTIONS[name])
    if in_ssa:
        func_ir.blocks = numba_ssa._run_ssa(func_ir.blocks)
    cfg = analysis.compute_cfg_from_blocks(func_ir.blocks)
    usedefs = analysis.compute_use_defs(func_ir.blocks)
    mine = liveness.live_map_on_bitsets(cfg, func_ir.blocks, usedefs.usemap, usedefs.defmap)
    theirs = analysis.compute_live_map.__wrapped__(cfg, func_ir.blocks, usedefs.usemap,
                                                   usedefs.defmap)
    assert list(mine) == list(theirs) and mine == theirs
    assert any(mine.values())
