"""3-vector algebra on float64 tuples, and fma: the one fused multiply-add of the kernels.

The kernels compile without floating-point contraction (kernels.jit says why) and fuse a * b + c
where this module says so, with fma: an explicit fused multiply-add is one rounding wherever it
is inlined, so every kernel variant computes the same bits.
"""
import math

from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from .jit import kernel


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c with one rounding (llvm.fma: one instruction where the CPU has FMA)."""
    if not all(isinstance(t, (types.Float, types.Integer)) for t in (a, b, c)):
        return None
    sig = types.float64(a, b, c)

    def codegen(context, builder, signature, args):
        values = [context.cast(builder, v, t, types.float64) for v, t in zip(args, signature.args)]
        double = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [double],
                                              ir.FunctionType(double, [double] * 3))
        return builder.call(fn, values)
    return sig, codegen


@kernel
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@kernel
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@kernel
def scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


@kernel
def mul(a, b):
    return (a[0] * b[0], a[1] * b[1], a[2] * b[2])


@kernel
def madd(a, b, s):
    """a + b * s, fused."""
    return (fma(b[0], s, a[0]), fma(b[1], s, a[1]), fma(b[2], s, a[2]))


@kernel
def mul_add(a, b, c):
    """a * b + c component by component, fused."""
    return (fma(a[0], b[0], c[0]), fma(a[1], b[1], c[1]), fma(a[2], b[2], c[2]))


@kernel
def dot(a, b):
    """Fused as GCC and Clang contract it (-ffp-contract=fast)."""
    return fma(a[2], b[2], fma(a[1], b[1], a[0] * b[0]))


@kernel
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@kernel
def normalize(a):
    return scale(a, 1.0 / math.sqrt(dot(a, a)))


@kernel
def max_abs(a):
    return max(abs(a[0]), abs(a[1]), abs(a[2]))


@kernel
def max_component(a):
    return max(a[0], a[1], a[2])


@kernel
def orthonormal_basis(n):
    """Two unit vectors completing the unit vector n to a right-handed frame, without a branch on
    a threshold (Duff et al. 2017, "Building an Orthonormal Basis, Revisited")."""
    sign = math.copysign(1.0, n[2])
    a = -1.0 / (sign + n[2])
    b = n[0] * n[1] * a
    u = (fma(sign * n[0] * n[0], a, 1.0), sign * b, -sign * n[0])
    v = (b, fma(n[1] * n[1], a, sign), -n[1])
    return u, v


@kernel
def from_local(u, v, n, x, y, z):
    """The world vector x u + y v + z n."""
    return (fma(n[0], z, fma(v[0], y, u[0] * x)), fma(n[1], z, fma(v[1], y, u[1] * x)),
            fma(n[2], z, fma(v[2], y, u[2] * x)))
