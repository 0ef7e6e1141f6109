"""The inliner patch (tracer.kernels.inlining) is active and inlines correctly."""
import numpy as np
from numba import njit

from tracer.kernels import inlining


def test_the_patch_is_installed_with_this_numba():
    from numba.core import inline_closurecall
    assert inlining.install()
    assert getattr(inline_closurecall.InlineWorker.inline_ir, "_paintfarm_shared_memo", False)
    assert getattr(inline_closurecall.InlineWorker.run_untyped_passes, "_paintfarm_kept", False)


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
