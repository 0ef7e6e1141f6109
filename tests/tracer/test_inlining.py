"""The inliner patch (tracer.kernels.inlining) is active and inlines correctly."""
import numpy as np
from numba import njit

from tracer.kernels import inlining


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
