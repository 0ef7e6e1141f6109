"""The one njit configuration every kernel uses.

``error_model='numpy'`` drops Python's ZeroDivisionError checks from the inner loops (a division
by zero gives inf/NaN, which the film's invalid-sample check catches). No fastmath: it would let
LLVM assume no NaN exists and delete exactly that check, and it makes results depend on the
compiler's reassociation. ``cache=True`` keeps compiled code on disk between processes.
"""
from numba import njit

kernel = njit(cache=True, error_model="numpy", nogil=True)
