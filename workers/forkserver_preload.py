"""What the fork server does once, before it forks any child (workers.lifeline): import what
every worker and compile process needs, and set up Numba's compiler.

Numba prepares its typing and target contexts (LLVM's target machine, every registry of
typed functions) on the first compile or cached-kernel load of a process: about 0.4 s of CPU.
Done here, each forked child inherits it, and a worker loads its scene's cached kernel and
renders its first tile in about 0.06 s instead of 0.5 s. One compile of a one-line function,
through the public API, is what sets it up; it is not cached, so nothing is written.

Embree is left for each child to load (tracer.embree loads it on first use, not on import): its
device starts TBB's worker threads, which a forked child would not have, and whether it loads
at all depends on the child's PAINTFARM_EMBREE."""
import numba
import numpy  # noqa: F401

import tracer  # noqa: F401
from workers import compiler, local  # noqa: F401


@numba.njit(cache=False)
def _one_more(x):
    return x + 1


_one_more(1)
