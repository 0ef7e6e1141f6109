"""Numba's SSA reconstruction without its pass over every block per variable: the same IR, less
compiling.

Numba rebuilds SSA form (``numba.core.ssa._run_ssa``) after a function's helpers are inlined:
for each variable assigned more than once (a violator), it rewrites every block of the function
twice, once to give each assignment a fresh name and once to point each use at its reaching
definition. The cost grows with violators x statements, and a kernel whose helpers are all
inlined is large in both: in the universal kernel's compile it was 11.8 s of 66 s of CPU
(Numba's own pass timings).

A block that never mentions the variable comes out of both rewrites unchanged (the handlers
only touch an assignment to it and a statement that uses it). The patch rewrites only the
blocks that mention it, in the same order, and keeps the others; where the algorithm places a
phi node in a kept block, that block is copied first, so no input block gains a phi node (what
Numba's rewrite changes in its input, the argument lists its statement copies share, changes
here too). Which blocks mention a variable is read once per function: rewriting one variable
renames only that variable and adds phi nodes of it only, so no other variable's blocks change.
The result is the same IR, statement for statement (tests/tracer/test_inlining.py compares the
two on the kernels' functions); tests/tracer/test_kernel_variants.py checks every feature's
image against images rendered before this change, bit for bit.

Checked against Numba 0.68.1: where a Numba release names what is used here otherwise,
``install`` leaves Numba as it is (slower compiles, same code) and tests/tracer/test_inlining.py
fails, so that nobody loses the time unknowingly.
"""
from __future__ import annotations

import functools

#: What the patched _run_ssa calls in numba.core.ssa.
_USED = ("_run_ssa", "_iterated_domfronts", "_find_defs_violators", "_CacheListVars",
         "_make_states", "_run_block_rewrite", "_FreshVarHandler", "_FixSSAVars",
         "_compute_phi_locations", "compute_cfg_from_blocks", "defaultdict", "errors", "ir")


def install() -> bool:
    """Patch numba.core.ssa._run_ssa once per process; False where its internals differ."""
    try:
        from numba.core import ssa
    except ImportError:
        return False
    if not all(hasattr(ssa, name) for name in _USED):
        return False
    if getattr(ssa._run_ssa, "_paintfarm_mentions", False):
        return True
    ssa._run_ssa = _patched(ssa)
    return True


def _mentions(blocks) -> dict[str, list]:
    """Variable name -> the labels of the blocks that mention it (assign or use), in block
    order."""
    out: dict[str, list] = {}
    for label, block in blocks.items():
        names = set()
        for stmt in block.body:
            names.update(var.name for var in stmt.list_vars())
        for name in names:
            out.setdefault(name, []).append(label)
    return out


def _patched(ssa):
    original = ssa._run_ssa

    def rewrite(blocks, labels, states, handler):
        """ssa._run_block_rewrite of the blocks at labels; every other block kept as it is."""
        rewritten = ssa._run_block_rewrite({label: blocks[label] for label in labels}, states,
                                           handler)
        out = dict(blocks)  # the same keys in the same order
        out.update(rewritten)
        return out

    @functools.wraps(original)
    def _run_ssa(blocks):
        if not blocks:
            return {}
        cfg = ssa.compute_cfg_from_blocks(blocks)
        df_plus = ssa._iterated_domfronts(cfg)
        violators = ssa._find_defs_violators(blocks, cfg)
        cache_list_vars = ssa._CacheListVars()
        mentions = _mentions(blocks)
        for varname in violators:
            labels = mentions.get(varname, [])
            # ssa._fresh_vars: fresh names for the assignments to varname.
            states = ssa._make_states(blocks)
            states["varname"] = varname
            states["defmap"] = defmap = ssa.defaultdict(list)
            blocks = rewrite(blocks, labels, states, ssa._FreshVarHandler())
            # ssa._fix_ssa_vars: each use to its reaching definition, phi nodes where needed.
            before = blocks
            states = ssa._make_states(blocks)
            states["varname"] = varname
            states["defmap"] = defmap
            states["phimap"] = phimap = ssa.defaultdict(list)
            states["cfg"] = cfg
            states["phi_locations"] = ssa._compute_phi_locations(df_plus, defmap)
            blocks = rewrite(blocks, labels, states, ssa._FixSSAVars(cache_list_vars))
            for label, philist in phimap.items():
                block = blocks[label]
                if block is before[label]:  # kept, not rewritten: a copy takes the phi nodes
                    block = blocks[label] = ssa.ir.Block(scope=block.scope, loc=block.loc)
                    block.body = list(before[label].body)
                block.body = philist + block.body
        if ssa.compute_cfg_from_blocks(blocks) != cfg:
            raise ssa.errors.CompilerError("CFG mutated in SSA pass")
        return blocks

    _run_ssa._paintfarm_mentions = True
    return _run_ssa
