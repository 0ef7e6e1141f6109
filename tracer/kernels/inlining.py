"""Numba's IR inliner without its quadratic copy: the same inlined IR, minutes less compiling.

Every kernel helper is inlined at Numba IR level (``jit.kernel``). Before it inlines a callee,
Numba copies the callee's IR block by block, each block with a ``copy.deepcopy`` of its own
(``InlineWorker.inline_ir``). A block refers to the function's scope, which holds every variable
of the function, so each block's copy copies the whole scope again: the cost grows with blocks
x variables, and an inlined helper that has itself inlined others is large in both. Profiled on
a kernel with conductors, rough glass, textures and a sky (cProfile, one compile): 443 s of
578 s were these copies, 32 s type inference, 15 s lowering.

The fix keeps Numba's algorithm and changes what one copy shares: while ``inline_ir`` runs,
the blocks it deep-copies share one memo, so one copy of the callee IR holds one copy of its
scope (as the original IR has one scope that all its blocks share) instead of one per block.
The copied IR has the same statements, variables and control flow, so the code Numba generates
is the same: tests/tracer/test_kernel_variants.py checks every feature's image against images
rendered before this change, bit for bit.

A second saving: Numba runs a helper's untyped passes (bytecode to IR, with its own helpers
inlined into it) afresh at every call site it inlines, though the result depends only on the
helper: ``run_untyped_passes`` is kept per helper (and typing and target context) and reused,
the IR copied before each inline as before. In the room's kernel 49 of 94 such runs were
repeats; compiles took 4-10% less (the room 12.5 -> 11.2 s, the textured OBJ 25.1/22.1 ->
23.5/21.4 s, the metals 26.7/25.5 -> 25.0/24.7 s CPU, alternating runs), same bits.

Checked against Numba 0.68.1 (pyproject.toml allows 0.60 to 0.69): where a Numba release names
what is patched here otherwise, ``install`` leaves Numba as it is (slower compiles, same code),
and tests/tracer/test_inlining.py fails so that nobody loses the minutes unknowingly.
"""
from __future__ import annotations

import copy
import functools
import threading
from collections import OrderedDict

from ..constants import UNTYPED_IR_KEPT

_state = threading.local()  # the memo of the inline_ir call running on this thread, if any


class _CopyWithSharedBlockMemo:
    """Stands in for the ``copy`` module inside Numba's inliner: a block deep-copied without a
    memo while ``inline_ir`` runs uses that call's memo; everything else is plain ``copy``."""

    def __init__(self, block_type):
        self._block_type = block_type

    def __getattr__(self, name):
        return getattr(copy, name)

    def deepcopy(self, x, memo=None):
        shared = getattr(_state, "memo", None)
        if memo is None and shared is not None and isinstance(x, self._block_type):
            return copy.deepcopy(x, shared)
        return copy.deepcopy(x, memo)


def install() -> bool:
    """Patch Numba's inliner once per process; False where its internals are not as expected."""
    try:
        from numba.core import inline_closurecall, ir
        worker = inline_closurecall.InlineWorker
        original = worker.inline_ir
    except (ImportError, AttributeError):
        return False
    if getattr(original, "_paintfarm_shared_memo", False):
        return True
    if getattr(inline_closurecall, "copy", None) is not copy:
        return False

    @functools.wraps(original)
    def inline_ir(self, *args, **kwargs):
        outer = getattr(_state, "memo", None)
        _state.memo = {}  # one memo per inlined call site: its copies never leak into the next
        try:
            return original(self, *args, **kwargs)
        finally:
            _state.memo = outer

    inline_ir._paintfarm_shared_memo = True
    inline_closurecall.copy = _CopyWithSharedBlockMemo(ir.Block)
    worker.inline_ir = inline_ir
    _keep_untyped_ir(worker)
    return True


def _keep_untyped_ir(worker) -> None:
    """InlineWorker.run_untyped_passes once per (helper, SSA or not, contexts, compile flags).
    Its result is only read: inline_ir copies the callee's IR before it changes anything."""
    original = getattr(worker, "run_untyped_passes", None)
    if original is None or hasattr(original, "_paintfarm_kept_ir"):
        return
    kept: OrderedDict = OrderedDict()

    @functools.wraps(original)
    def run_untyped_passes(self, func, enable_ssa=False):
        flags = self.flags.values() if self.flags is not None else {}
        key = (func, enable_ssa, id(self.typingctx), id(self.targetctx),
               tuple(sorted((k, repr(v)) for k, v in flags.items() if k != "enable_ssa")))
        found = kept.get(key)
        if found is None:
            found = kept[key] = original(self, func, enable_ssa)
            while len(kept) > UNTYPED_IR_KEPT:
                kept.popitem(last=False)
        else:
            kept.move_to_end(key)
        return found

    run_untyped_passes._paintfarm_kept_ir = kept  # marks the patch; tests/tracer/test_inlining.py reads it
    worker.run_untyped_passes = run_untyped_passes
