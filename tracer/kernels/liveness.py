"""Numba's live-variable analysis on bit sets: the same answer, less compiling.

Numba computes which variables are live at the entry of each block
(``numba.core.analysis.compute_live_map``) after most of its IR passes, to place the variables'
deletions. It iterates two dataflow equations to their fixed point over Python sets of variable
names: first the variables defined or used in any block that reaches a block, then the live
ones. In a kernel whose helpers are all inlined both sets hold most of the function's thousands
of variables at each of its thousands of blocks, so every union copies thousands of strings:
cProfile of the universal kernel's compile put 20 s of its 120 s (profiled) in the first
equation alone.

The patch runs the same equations, in the same block order to the same fixed point, on Python
integers used as bit sets (one bit per variable, numbered once per call): a union is then one
operation over a few hundred machine words. The answer is converted back to the sets Numba
reads. A monotone dataflow equation has one least fixed point, and the iteration is Numba's own,
so the live map is the same, set for set (tests/tracer/test_inlining.py compares the two on
the kernels' own functions; tests/tracer/test_kernel_variants.py checks every feature's image
against images rendered before this change, bit for bit).

Checked against Numba 0.68.1: where a Numba release names what is patched here otherwise,
``install`` leaves Numba as it is (slower compiles, same code) and tests/tracer/test_inlining.py
fails.
"""
from __future__ import annotations

import functools


def install() -> bool:
    """Patch compute_live_map where Numba's IR passes call it; False where it is not there."""
    try:
        from numba.core import analysis, ir_utils
    except ImportError:
        return False
    original = getattr(analysis, "compute_live_map", None)
    if getattr(original, "_paintfarm_bitsets", False):
        return True
    if original is None or getattr(ir_utils, "compute_live_map", None) is not original:
        return False
    patched = _patched(original)
    analysis.compute_live_map = patched
    ir_utils.compute_live_map = patched
    return True


def _patched(original):
    @functools.wraps(original)
    def compute_live_map(cfg, blocks, var_use_map, var_def_map):
        return live_map_on_bitsets(cfg, blocks, var_use_map, var_def_map)

    compute_live_map._paintfarm_bitsets = True
    return compute_live_map


def live_map_on_bitsets(cfg, blocks, var_use_map, var_def_map) -> dict:
    """numba.core.analysis.compute_live_map's answer: block -> the variables live at its entry."""
    bit: dict[str, int] = {}
    names: list[str] = []

    def as_bits(variables) -> int:
        out = 0
        for name in variables:
            i = bit.get(name)
            if i is None:
                i = bit[name] = len(names)
                names.append(name)
            out |= 1 << i
        return out

    topo_order = cfg.topo_order()
    uses = {label: as_bits(v) for label, v in var_use_map.items()}
    defs = {label: as_bits(v) for label, v in var_def_map.items()}
    successors = {label: [s for s, _ in cfg.successors(label)] for label in topo_order}
    predecessors = {label: [p for p, _ in cfg.predecessors(label)] for label in topo_order}

    def progress(dct) -> tuple:
        return tuple(v.bit_count() for v in dct.values())

    def fix_point(step, dct) -> None:
        old, new = None, progress(dct)
        while old != new:
            step(dct)
            old, new = new, progress(dct)

    # The variables defined or used in any block that reaches each block (Numba's def_reach).
    # A dict that grows in the order Numba's defaultdict does, so the progress tuples compare
    # the same blocks.
    reach: dict = {}

    def def_reach(dct) -> None:
        for label in topo_order:
            here = dct.get(label, 0) | defs.get(label, 0) | uses.get(label, 0)
            dct[label] = here
            for out in successors[label]:
                dct[out] = dct.get(out, 0) | here

    # Live at each block's entry: used there, or live at a successor and reaching, and not
    # defined here (Numba's liveness).
    live = {label: uses.get(label, 0) for label in blocks.keys()}

    def liveness(dct) -> None:
        for label in reversed(topo_order):
            live_here = dct[label]
            for inc in predecessors[label]:
                dct[inc] |= (live_here & reach.get(inc, 0)) & ~defs.get(inc, 0)

    fix_point(def_reach, reach)
    fix_point(liveness, live)
    return {label: _names(v, names) for label, v in live.items()}


def _names(bits: int, names: list[str]) -> set[str]:
    out = set()
    while bits:
        low = bits & -bits
        out.add(names[low.bit_length() - 1])
        bits ^= low
    return out
