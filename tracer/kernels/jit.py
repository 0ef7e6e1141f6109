"""The njit configurations every kernel uses.

Two decorators, one set of options:

- ``kernel`` (``inline="always"``): inlined into its caller at Numba IR level, so the path loop
  is one body for LLVM and a feature flag that is off deletes its code before LLVM sees it.
  Without it Numba calls a helper through its full argument list (arrays passed as structs,
  tuples returned through memory): the Cornell box (triangles in a linear loop) traced 3x
  fewer samples/s with the triangle helpers called rather than inlined.
- ``shared_kernel``: compiled once on its own (its own ``kernel`` helpers inlined into it),
  cached on disk, and called by every specialised variant: a new feature set does not compile
  it again. For the sample generators (called ~9 times a bounce, each call site pulling in the
  whole Sobol'/Halton/random chain), Numba-IR inlining was most of the compile time:
  smallpaint's kernel compiled in 34.8 s all inlined, 11.8 s with them shared (same bits,
  README "Cold start"). The BVH traversal stays inlined: called, a 72-triangle mesh scene
  traced 0.72x the samples/s (one run on a busy machine), for 18 s instead of 74 s compiling.
  Embree's ray query (kernels.embree) and the texture lookup are shared too, taking the few
  arrays they read rather than the geometry tuple: inlined at every closest_hit and shadow ray
  they were most of a triangle variant's compile (the textured OBJ 43 s -> 23 s, and it traced
  faster, not slower). The samplers return no raw product a caller could fuse into a
  multiply-add (a sample is an integer times 2^-53, exact), so calling rather than inlining
  them changes no bit: tests/tracer/test_kernel_variants.py renders scenes of every feature
  against images of the all-inlined kernels.

Options both share:
- no fastmath flag: every multiply and add rounds on its own, except where kernels.vec.fma
  fuses them explicitly (dot products, a + b * t, the plane and triangle tests, the camera
  ray). LLVM's own contraction (``fastmath={"contract"}``, which these kernels had) fuses
  wherever a multiply and an add meet in one basic block, and that depends on the code around them: the universal kernel and a
  scene's own variant then differed in the last bit of a few pixels in 10,000 (the room at
  96x96, 8 spp; a sphere light's pdf merged from four branches instead of two). Explicit fusion
  gives every variant the same bits (docs/performance.md, "The universal kernel"). No
  flag that assumes NaN away (the film's invalid-sample check relies on NaN) or reassociates
  sums.
- ``error_model="numpy"``: no ZeroDivisionError checks in the inner loops; a division by zero
  gives inf or NaN, which the invalid-sample check catches.
- ``cache=True``: compiled code is kept on disk, in a folder versioned by the kernel sources.
"""
import numba
from numba import njit

from ..cache import cache_dir
from . import inlining, liveness, ssa

# Before any kernel compiles, Numba's IR passes made cheaper on the kernels' large inlined
# bodies; each computes what Numba's own does (its module says how that is checked).
inlining.install()  # the inliner: far less time copying IR
ssa.install()  # SSA reconstruction: only the blocks that mention each variable
liveness.install()  # live variables: bit sets instead of sets of names

# Every kernel's cache lives in the folder of this exact kernel source version (tracer.cache).
numba.config.CACHE_DIR = str(cache_dir())

_OPTIONS = dict(cache=True, error_model="numpy", nogil=True, fastmath=False)

kernel = njit(inline="always", **_OPTIONS)
shared_kernel = njit(**_OPTIONS)
