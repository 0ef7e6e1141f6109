"""The one njit configuration every kernel uses.

- ``inline="always"``: every helper is inlined into its caller at Numba IR level, so the path
  loop is one body for LLVM. Without it Numba calls each helper through its full argument list
  (arrays passed as structs, tuples returned through memory): 0.75x the C++ baseline's speed
  against 0.89x with it (bench/vs_cpp.sh, same machine, same session).
- ``fastmath={"contract"}``: lets LLVM fuse a*b+c into FMA instructions, as GCC does by default
  (-ffp-contract=fast); 0.89x -> 1.03x. Only contraction: no flag that assumes NaN away (the film's
  invalid-sample check relies on NaN) or reassociates sums (results stay bit-reproducible).
- ``error_model="numpy"``: no ZeroDivisionError checks in the inner loops; a division by zero
  gives inf or NaN, which the invalid-sample check catches.
- ``cache=True``: compiled code is kept on disk, in a folder versioned by the kernel sources.
"""
import numba
from numba import njit

from ..cache import cache_dir

# Every kernel's cache lives in the folder of this exact kernel source version (tracer.cache).
numba.config.CACHE_DIR = str(cache_dir())

kernel = njit(cache=True, error_model="numpy", nogil=True, inline="always", fastmath={"contract"})
